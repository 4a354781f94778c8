#!/usr/bin/env python3
"""Builds a corpus of malicious xmap repositories for t3400-malicious.sh.

Usage: make-malicious-corpus.py BASE OUTDIR

BASE is an honest xmap repository with at least two recorded nodes (one with an odometry edge)
and a tombstone. For every case, OUTDIR/CASE.git is a bare clone of BASE whose main carries one
more commit, made with git plumbing, whose state is hostile in one way. OUTDIR/cases.tsv lists
CASE <tab> what xmap's refusal must say <tab> what the case is. Objects git itself would refuse
to write (unsorted or duplicate entries) are written with hash-object --literally.
"""
import os
import struct
import subprocess
import sys
import zlib

BASE, OUT = sys.argv[1], sys.argv[2]
os.makedirs(OUT, exist_ok=True)
ENV = dict(os.environ, GIT_AUTHOR_NAME="mallory", GIT_AUTHOR_EMAIL="mallory@xmap",
           GIT_COMMITTER_NAME="mallory", GIT_COMMITTER_EMAIL="mallory@xmap")


def git(repo, *args, data=None):
    r = subprocess.run(["git", "-C", repo, *args], input=data, capture_output=True, env=ENV, check=True)
    return r.stdout


def write(repo, kind, data, literally=False):
    args = ["hash-object", "-w", "-t", kind, "--stdin"] + (["--literally"] if literally else [])
    return git(repo, *args, data=data).decode().strip()


def read_tree(repo, tree):
    """A tree's entries as (mode, name, hex id), from the raw object."""
    raw = git(repo, "cat-file", "tree", tree)
    out, i = [], 0
    while i < len(raw):
        sp = raw.index(b" ", i)
        nul = raw.index(b"\0", sp)
        out.append((raw[i:sp].decode(), raw[sp + 1:nul].decode(), raw[nul + 1:nul + 21].hex()))
        i = nul + 21
    return out


def tree_bytes(entries):
    return b"".join(m.encode() + b" " + n.encode() + b"\0" + bytes.fromhex(h) for m, n, h in entries)


def git_sorted(entries):
    return sorted(entries, key=lambda e: e[1] + ("/" if e[0] == "40000" else ""))


def mktree(repo, entries, literally=False, keep_order=False):
    return write(repo, "tree", tree_bytes(entries if keep_order else git_sorted(entries)), literally)


def replace(repo, tree, path, new):
    """The tree `tree` with `path` (a list of names) set to the entry `new` (mode, hex), or
    removed when `new` is None; returns the new tree id."""
    entries = read_tree(repo, tree)
    name = path[0]
    rest = [e for e in entries if e[1] != name]
    if len(path) == 1:
        if new is not None:
            rest.append((new[0], name, new[1]))
    else:
        sub = next(e for e in entries if e[1] == name)
        rest.append(("40000", name, replace(repo, sub[2], path[1:], new)))
    return mktree(repo, rest)


def first_leaf(repo, tree, top):
    """The path (list) and entry of the first blob under `top` of the state."""
    def walk(t, path):
        for m, n, h in read_tree(repo, t):
            if m == "40000":
                found = walk(h, path + [n])
                if found:
                    return found
            else:
                return path + [n], (m, h)
        return None
    sub = next(e for e in read_tree(repo, tree) if e[1] == top)
    return walk(sub[2], [top])


def with_summary(repo, tree, **delta):
    text = git(repo, "cat-file", "blob", f"{tree}:summary").decode()
    s = dict(line.split() for line in text.splitlines())
    for k, v in delta.items():
        s[k] = str(int(s[k]) + v)
    blob = write(repo, "blob", "".join(f"{k} {s[k]}\n" for k in ("nodes", "edges", "tombstones", "bytes")).encode())
    return replace(repo, tree, ["summary"], ("100644", blob))


cases = []


def case(name, expect, what, build):
    repo = os.path.join(OUT, name + ".git")
    subprocess.run(["git", "clone", "-q", "--bare", BASE, repo], check=True, env=ENV)
    head = git(repo, "rev-parse", "main").decode().strip()
    tree = git(repo, "rev-parse", "main^{tree}").decode().strip()
    new_tree = build(repo, tree)
    commit = git(repo, "commit-tree", new_tree, "-p", head, "-m", "hostile: " + name).decode().strip()
    git(repo, "update-ref", "refs/heads/main", commit)
    cases.append((name, expect, what))


def leaves(repo, tree, top):
    """Every (path, (mode, id)) of a blob under `top` of the state."""
    out = []

    def walk(t, path):
        for m, n, h in read_tree(repo, t):
            if m == "40000":
                walk(h, path + [n])
            else:
                out.append((path + [n], (m, h)))
    walk(next(e for e in read_tree(repo, tree) if e[1] == top)[2], [top])
    return out


def edged_leaf(repo, tree):
    """The node with the largest blob: one with an edge, whose pose ends the blob."""
    return max(leaves(repo, tree, "nodes"), key=lambda l: int(git(repo, "cat-file", "-s", l[1][1])))


def node_blob(repo, tree):
    path, (_, h) = edged_leaf(repo, tree)
    return path, bytearray(git(repo, "cat-file", "blob", h))


def set_node(repo, tree, data):
    path, _ = edged_leaf(repo, tree)
    return replace(repo, tree, path, ("100644", write(repo, "blob", bytes(data))))


def root_entry(name, mode="100644", blob_data=b"junk\n"):
    def build(repo, tree):
        entries = read_tree(repo, tree) + [(mode, name, write(repo, "blob", blob_data))]
        return mktree(repo, entries, literally=True)
    return build


case("dotdot", "not part of an xmap state", "a '..' entry in the root tree", root_entry(".."))
case("dotgit", "not part of an xmap state", "a '.git' entry in the root tree", root_entry(".git"))


def unsorted(repo, tree):
    return mktree(repo, list(reversed(git_sorted(read_tree(repo, tree)))), literally=True, keep_order=True)


case("unsorted", "unsorted or duplicated", "root tree entries in reverse order", unsorted)


def duplicate(repo, tree):
    path, entry = first_leaf(repo, tree, "nodes")
    leaf_parent = path[:-1]
    t = tree
    for p in leaf_parent:
        t = next(e for e in read_tree(repo, t) if e[1] == p)[2]
    entries = git_sorted(read_tree(repo, t))
    dup = mktree(repo, entries[:1] + entries, literally=True, keep_order=True)
    out = tree
    # hang the duplicating leaf tree where the original was
    return replace(repo, out, leaf_parent, ("40000", dup))


case("duplicate", "unsorted or duplicated", "a node entry twice in its leaf tree", duplicate)


def mode(m):
    def build(repo, tree):
        path, (_, h) = first_leaf(repo, tree, "nodes")
        return replace(repo, tree, path, (m, h))
    return build


case("exec-mode", "mode 100755", "a node blob with mode 100755", mode("100755"))
case("symlink", "mode 120000", "a node entry that is a symlink", mode("120000"))
case("gitlink", "mode 160000", "a node entry that is a submodule (gitlink)", mode("160000"))


def bomb(repo, tree):
    # 96 MiB of zeros: under 100 KiB in the pack, over the 64 MiB limit of one blob
    path, _ = first_leaf(repo, tree, "nodes")
    size = 96 << 20
    raw = zlib.compress(b"blob %d\0" % size + bytes(size), 9)
    blob_dir = os.path.join(repo, "objects")
    h = git(repo, "hash-object", "-t", "blob", "--stdin", data=bytes(size)).decode().strip()
    os.makedirs(os.path.join(blob_dir, h[:2]), exist_ok=True)
    with open(os.path.join(blob_dir, h[:2], h[2:]), "wb") as f:
        f.write(raw)
    return replace(repo, tree, path, ("100644", h))


case("zlib-bomb", "over the limit", "a node blob of 96 MiB of zeros (100 KiB compressed)", bomb)
case("truncated", "truncated", "a node blob cut short",
     lambda repo, tree: set_node(repo, tree, node_blob(repo, tree)[1][:30]))


def trailing(repo, tree):
    return set_node(repo, tree, node_blob(repo, tree)[1] + b"\0")


case("trailing-bytes", "trailing bytes", "a node blob with a byte after its end", trailing)


def nan_pose(repo, tree):
    b = node_blob(repo, tree)[1]
    b[-56:-48] = struct.pack("<d", float("nan"))
    return set_node(repo, tree, b)


case("nan-pose", "bad pose", "a NaN in the pose of a node's edge", nan_pose)


def non_unit(repo, tree):
    b = node_blob(repo, tree)[1]
    b[-32:-24] = struct.pack("<d", 2.0)
    return set_node(repo, tree, b)


case("non-unit-rotation", "bad pose", "a rotation quaternion of norm 2 in a node's edge", non_unit)


def deep(repo, tree):
    path, (_, h) = first_leaf(repo, tree, "nodes")
    inner = mktree(repo, [("100644", path[-1], h)])
    return replace(repo, tree, path, ("40000", inner))


case("deep-tree", "want 100644", "a directory where a node blob belongs (a tree one level too deep)", deep)


def enormous(repo, tree):
    path, (_, h) = first_leaf(repo, tree, "nodes")
    entries = [("100644", "%08x-0000-4000-8000-%012x" % (0xabc00000, i), h) for i in range(70000)]
    big = mktree(repo, entries)
    return replace(repo, tree, path[:-1], ("40000", big))


case("enormous-tree", "too many entries", "a leaf tree of 70000 entries", enormous)


def bad_tombstone(repo, tree):
    path, (_, h) = first_leaf(repo, tree, "tombstones")
    data = bytearray(git(repo, "cat-file", "blob", h))
    return replace(repo, tree, path, ("100644", write(repo, "blob", bytes(data[:-3]))))


case("bad-supersession", "truncated at id", "a tombstone (supersession record) cut short", bad_tombstone)


def forged_format(repo, tree):
    text = git(repo, "cat-file", "blob", f"{tree}:format").decode().replace("features=1000", "features=500")
    return replace(repo, tree, ["format"], ("100644", write(repo, "blob", text.encode())))


case("forged-format", "made with other features", "a format file with other ORB parameters", forged_format)


def other_vocabulary(repo, tree):
    fake = write(repo, "blob", b"not the fleet's vocabulary\n")
    text = git(repo, "cat-file", "blob", f"{tree}:format").decode()
    lines = [("vocabulary " + fake) if l.startswith("vocabulary ") else l for l in text.splitlines()]
    t = replace(repo, tree, ["format"], ("100644", write(repo, "blob", ("\n".join(lines) + "\n").encode())))
    return replace(repo, t, ["vocabulary"], ("100644", fake))


case("vocabulary-mismatch", "made with another place vocabulary", "a state made with another vocabulary",
     other_vocabulary)
case("summary-lie", "does not add up", "a summary that claims one node more",
     lambda repo, tree: with_summary(repo, tree, nodes=1))


def vanish(repo, tree):
    path, _ = first_leaf(repo, tree, "nodes")
    return replace(repo, tree, path, None)


case("vanished-node", "empty directory", "a node taken out of the state, leaving its directory empty", vanish)

def oversized_format(repo, tree):
    text = git(repo, "cat-file", "blob", f"{tree}:format") + b"#" * 8192 + b"\n"
    return replace(repo, tree, ["format"], ("100644", write(repo, "blob", text)))


case("oversized-format", "malformed xmap format file", "a format file of 8 KiB", oversized_format)


def not_uuid(repo, tree):
    path, (m, h) = edged_leaf(repo, tree)
    t = replace(repo, tree, path, None)
    return replace(repo, t, path[:-1] + [path[-1].upper()], (m, h))


case("non-canonical-name", "not a canonical UUID", "a node named by its UUID in capitals", not_uuid)

with open(os.path.join(OUT, "cases.tsv"), "w") as f:
    for c in cases:
        f.write("\t".join(c) + "\n")
print(len(cases))
