#include "xmap/merge/verify.h"

#include <algorithm>
#include <map>

#include "xmap/model/codec.h"
#include "xmap/storage/patch.h"

namespace xmap {
namespace {

constexpr uint32_t kBlob = 0100644, kTree = 040000;

// git's tree order: names compared as if directories ended in '/'.
bool git_before(const Repository::TreeItem& a, const Repository::TreeItem& b) {
  std::string x = a.name + (a.mode == kTree ? "/" : ""), y = b.name + (b.mode == kTree ? "/" : "");
  return x < y;
}

struct NewEntry {
  EntryKind kind;
  Uuid id;
  std::string path;
  Oid blob;
};

class Verifier {
 public:
  Verifier(const Repository& view, const Oid& commit, const std::function<bool(const Oid&)>& trusted,
           std::unordered_set<std::string>& verified, const VerifyLimits& limits)
      : view_(view), commit_(commit), trusted_(trusted), verified_(verified), limits_(limits) {}

  Status fail(const std::string& path, const Oid& object, const std::string& why) const {
    return Error(Code::invalid, "refusing commit {}: '{}' ({}): {}", commit_.short_hex(), path, object.short_hex(), why);
  }

  bool skip(const Oid& id) const { return trusted_(id) || verified_.count(id.hex()); }

  Status tree(const Oid& id, int depth, EntryKind kind, const std::string& where) {
    if (skip(id)) return Status::Ok();
    XMAP_ASSIGN(auto entries, view_.list_tree(id));
    if (entries.empty()) return fail(where, id, "empty directory");
    if (entries.size() > limits_.max_tree_entries) return fail(where, id, "too many entries");
    for (size_t i = 0; i < entries.size(); ++i) {
      const auto& e = entries[i];
      std::string path = where + e.name;
      if (i && !git_before(entries[i - 1], e)) return fail(path, id, "tree entries are unsorted or duplicated");
      if (depth > 0) {
        if (!is_fanout_name(e.name)) return fail(path, e.id, "not a fan-out directory");
        if (e.mode != kTree) return fail(path, e.id, fmt::format("mode {:o}, want a directory", e.mode));
        XMAP_TRY(tree(e.id, depth - 1, kind, path + "/"));
        continue;
      }
      auto uuid = Uuid::parse(e.name);
      if (!uuid || uuid->to_string() != e.name) return fail(path, e.id, "not a canonical UUID");
      if (e.mode != kBlob) return fail(path, e.id, fmt::format("mode {:o}, want 100644", e.mode));
      if (entry_path(view_.format(), kind, *uuid) != path)
        return fail(path, e.id, fmt::format("belongs at '{}'", entry_path(view_.format(), kind, *uuid)));
    }
    verified_.insert(id.hex());
    return Status::Ok();
  }

  // Every entry the commit adds or changes, whatever objects we already hold: a blob we trust
  // under one kind of entry proves nothing under another (a node blob under matches/).
  Status blobs(const Oid& state, const std::vector<NewEntry>& fresh) {
    for (const NewEntry& n : fresh) {
      std::string key = fmt::format("{}:{}", entry_dir(n.kind), n.blob.hex());
      if (verified_.count(key)) continue;
      XMAP_ASSIGN(size_t size, view_.object_size(n.blob));
      if (size > limits_.max_blob) return fail(n.path, n.blob, fmt::format("{} bytes, over the limit of {}", size, limits_.max_blob));
      XMAP_ASSIGN(std::string data, view_.read_blob(n.blob));
      std::span bytes(reinterpret_cast<const uint8_t*>(data.data()), data.size());
      std::vector<Uuid> targets;   // ids the state must know (live or tombstoned): survivors
      std::vector<Uuid> contents;  // ids whose content the state must hold
      std::vector<EntryKind> absent;  // entries of n.id that must not exist
      std::optional<EntryKind> present;  // an entry of n.id that must exist
      auto check_id = [&](const Uuid& id) -> Status {
        if (id != n.id) return fail(n.path, n.blob, fmt::format("the blob is for {}", id.to_string()));
        return Status::Ok();
      };
      switch (n.kind) {
        case EntryKind::node:
        case EntryKind::superseded: {
          auto node = decode_node(bytes);
          if (!node.ok()) return fail(n.path, n.blob, node.status().message());
          XMAP_TRY(check_id(node->id));
          // Edges may lead out of the state: a robot that bought some products of a map holds
          // part of it, and an edge to a node it does not hold is a frontier (fsck counts them).
          if (n.kind == EntryKind::node) absent = {EntryKind::tombstone, EntryKind::superseded};
          else { absent = {EntryKind::node}; present = EntryKind::tombstone; }
          break;
        }
        case EntryKind::tombstone: {
          auto t = decode_tombstone(bytes);
          if (!t.ok()) return fail(n.path, n.blob, t.status().message());
          XMAP_TRY(check_id(t->id));
          absent = {EntryKind::node};
          if (t->superseded) {
            targets.push_back(t->superseded->by);
            present = EntryKind::superseded;
          } else {
            absent.push_back(EntryKind::superseded);
          }
          break;
        }
        case EntryKind::matches: {
          auto m = decode_matches(bytes);
          if (!m.ok()) return fail(n.path, n.blob, m.status().message());
          XMAP_TRY(check_id(m->id));
          contents.push_back(n.id);
          for (const Match& x : m->matches) contents.push_back(x.other);
          break;
        }
        case EntryKind::memory: {
          auto m = decode_memory(bytes);
          if (!m.ok()) return fail(n.path, n.blob, m.status().message());
          XMAP_TRY(check_id(m->id));
          contents.push_back(n.id);
          break;
        }
      }
      for (EntryKind k : absent) {
        XMAP_ASSIGN(auto twin, view_.entry(state, k, n.id));
        if (twin) return fail(n.path, n.blob, fmt::format("the node also has an entry in {}/", entry_dir(k)));
      }
      if (present) {
        XMAP_ASSIGN(auto twin, view_.entry(state, *present, n.id));
        if (!twin) return fail(n.path, n.blob, fmt::format("the node has no entry in {}/", entry_dir(*present)));
      }
      for (const Uuid& to : targets) {
        XMAP_ASSIGN(auto live, view_.entry(state, EntryKind::node, to));
        if (live) continue;
        XMAP_ASSIGN(auto tomb, view_.entry(state, EntryKind::tombstone, to));
        if (!tomb) return fail(n.path, n.blob, fmt::format("refers to {}, which the state does not hold", to.to_string()));
      }
      for (const Uuid& id : contents) {
        XMAP_ASSIGN(auto live, view_.entry(state, EntryKind::node, id));
        if (live) continue;
        XMAP_ASSIGN(auto sup, view_.entry(state, EntryKind::superseded, id));
        if (!sup) return fail(n.path, n.blob, fmt::format("refers to {}, whose content the state does not hold", id.to_string()));
      }
      verified_.insert(key);
    }
    return Status::Ok();
  }

  // The entries of an id the commit touched agree with each other, also where the commit only
  // removed some of them (superseded content taken away from under its record, say); and a node
  // that lost its content is named by no match list.
  Status consistent(const Oid& state, const Uuid& id, const std::optional<Oid>& old_matches) {
    std::map<EntryKind, Oid> has;
    for (EntryKind k : kEntryKinds) {
      XMAP_ASSIGN(auto e, view_.entry(state, k, id));
      if (e) has[k] = *e;
    }
    auto bad = [&](EntryKind at, const std::string& why) {
      auto e = has.find(at);
      return fail(entry_path(view_.format(), at, id), e != has.end() ? e->second : commit_, why);
    };
    // Entries only grow: a node leaves the live map for superseded/ or under a deletion
    // tombstone, never out of the state (edges into it must still resolve).
    if (has.empty())
      return fail(entry_path(view_.format(), EntryKind::node, id), commit_, "the node left the state without a tombstone");
    const bool live = has.count(EntryKind::node), kept = has.count(EntryKind::superseded);
    std::optional<bool> supersession;
    if (auto t = has.find(EntryKind::tombstone); t != has.end()) {
      XMAP_ASSIGN(Tombstone tomb, view_.read_tombstone(t->second));
      supersession = tomb.superseded.has_value();
    }
    if (live && (supersession || kept)) return bad(EntryKind::node, "the node is live and also tombstoned or superseded");
    if (kept && supersession != true) return bad(EntryKind::superseded, "superseded content without a supersession record");
    if (supersession == true && !kept) return bad(EntryKind::tombstone, "a supersession record without the superseded content");
    if (!live && !kept) {
      if (has.count(EntryKind::matches))
        return bad(EntryKind::matches, "matches of a node whose content the state does not hold");
      if (has.count(EntryKind::memory))
        return bad(EntryKind::memory, "path memory of a node whose content the state does not hold");
      if (old_matches) {
        XMAP_ASSIGN(MatchList list, view_.read_matches(*old_matches));
        for (const Match& m : list.matches) {
          XMAP_ASSIGN(auto other, view_.entry(state, EntryKind::matches, m.other));
          if (!other) continue;
          XMAP_ASSIGN(MatchList theirs, view_.read_matches(*other));
          for (const Match& x : theirs.matches)
            if (x.other == id)
              return fail(entry_path(view_.format(), EntryKind::matches, m.other), *other,
                          fmt::format("refers to {}, whose content the state does not hold", id.to_string()));
        }
      }
    }
    return Status::Ok();
  }

 private:
  const Repository& view_;
  Oid commit_;
  const std::function<bool(const Oid&)>& trusted_;
  std::unordered_set<std::string>& verified_;
  const VerifyLimits& limits_;
};

}  // namespace

Status verify_commit(const Repository& view, const Oid& commit, const Format& ours,
                     const std::function<bool(const Oid&)>& trusted, std::unordered_set<std::string>& verified,
                     const VerifyLimits& limits) {
  XMAP_ASSIGN(CommitInfo info, view.read_commit(commit));
  Verifier v(view, commit, trusted, verified, limits);
  const Oid& state = info.tree;
  XMAP_ASSIGN(auto root, view.list_tree(state));
  std::optional<Oid> format_blob, summary_blob, vocabulary_blob;
  std::map<EntryKind, Oid> dirs;
  for (size_t i = 0; i < root.size(); ++i) {
    const auto& e = root[i];
    if (i && !git_before(root[i - 1], e)) return v.fail(e.name, state, "tree entries are unsorted or duplicated");
    auto want = [&](uint32_t mode, std::optional<Oid>& slot) -> Status {
      if (e.mode != mode) return v.fail(e.name, e.id, fmt::format("mode {:o}", e.mode));
      slot = e.id;
      return Status::Ok();
    };
    if (e.name == "format") XMAP_TRY(want(kBlob, format_blob));
    else if (e.name == "summary") XMAP_TRY(want(kBlob, summary_blob));
    else if (e.name == "vocabulary") XMAP_TRY(want(kBlob, vocabulary_blob));
    else if (auto kind = entry_kind_of_dir(e.name)) {
      std::optional<Oid> slot;
      XMAP_TRY(want(kTree, slot));
      dirs[*kind] = *slot;
    } else return v.fail(e.name, e.id, "not part of an xmap state");
  }
  if (!format_blob || !summary_blob) return v.fail("", state, "the state has no format or summary");
  XMAP_ASSIGN(size_t fsize, view.object_size(*format_blob));
  if (fsize > 4096) return v.fail("format", *format_blob, "oversized format file");
  XMAP_ASSIGN(std::string format_text, view.read_blob(*format_blob));
  if (format_text != ours.serialize()) {
    // Name what differs: a fleet shares its vocabulary and features, and a map made with
    // another cannot be compared with ours.
    auto theirs = Format::parse(format_text);
    if (theirs.ok() && theirs->vocabulary != ours.vocabulary)
      return v.fail("format", *format_blob,
                    fmt::format("made with another place vocabulary ({} here, {} there): maps made with different "
                                "vocabularies cannot be merged",
                                ours.vocabulary ? ours.vocabulary->short_hex() : "none",
                                theirs->vocabulary ? theirs->vocabulary->short_hex() : "none"));
    if (theirs.ok() && theirs->features != ours.features)
      return v.fail("format", *format_blob,
                    fmt::format("made with other features ('{}' here, '{}' there)", ours.features, theirs->features));
    return v.fail("format", *format_blob, "another format than this repository's");
  }
  if (vocabulary_blob != ours.vocabulary) return v.fail("vocabulary", state, "the state does not hold the vocabulary its format names");
  for (const auto& [kind, tree] : dirs) XMAP_TRY(v.tree(tree, ours.fanout, kind, std::string(entry_dir(kind)) + "/"));

  // What the commit changed against its first parent (or all of it): O(change).
  std::vector<RawChange> changes;
  std::optional<Oid> parent_state;
  if (!info.parents.empty()) {
    XMAP_ASSIGN(CommitInfo parent, view.read_commit(info.parents[0]));
    parent_state = parent.tree;
    XMAP_TRY(view.diff_states(parent.tree, state, changes));
  } else {
    for (EntryKind kind : kEntryKinds)
      XMAP_TRY(view.for_each(state, kind, [&](const Uuid& id, const Oid& b) {
        changes.push_back({kind, id, std::nullopt, b});
        return Status::Ok();
      }));
  }
  std::vector<NewEntry> fresh;
  std::map<Uuid, std::optional<Oid>> touched;  // id -> its match list in the parent, if changed
  for (const RawChange& c : changes) {
    if (c.new_blob) fresh.push_back({c.kind, c.id, entry_path(ours, c.kind, c.id), *c.new_blob});
    auto& old = touched[c.id];
    if (c.kind == EntryKind::matches && c.old_blob) old = c.old_blob;
  }
  XMAP_TRY(v.blobs(state, fresh));
  for (auto& [id, old_matches] : touched) {
    if (!old_matches && parent_state) {
      // The list did not change; if the node lost its content, its partners still must not
      // name it.
      XMAP_ASSIGN(old_matches, view.entry(*parent_state, EntryKind::matches, id));
    }
    XMAP_TRY(v.consistent(state, id, old_matches));
  }

  // The summary adds up: the first parent's (or nothing), plus what changed.
  XMAP_ASSIGN(size_t ssize, view.object_size(*summary_blob));
  if (ssize > 4096) return v.fail("summary", *summary_blob, "oversized summary");
  XMAP_ASSIGN(std::string stext, view.read_blob(*summary_blob));
  auto stored = Summary::parse(stext);
  if (!stored.ok()) return v.fail("summary", *summary_blob, stored.status().message());
  Summary expect;
  if (parent_state) {
    XMAP_ASSIGN(expect, view.summary(*parent_state));
  }
  for (const RawChange& c : changes) {
    if (c.old_blob) XMAP_TRY(account(view, c.kind, *c.old_blob, -1, expect));
    if (c.new_blob) XMAP_TRY(account(view, c.kind, *c.new_blob, +1, expect));
  }
  if (!(expect == *stored)) return v.fail("summary", *summary_blob, "does not add up to the state it describes");
  verified.insert(summary_blob->hex());
  return Status::Ok();
}

}  // namespace xmap
