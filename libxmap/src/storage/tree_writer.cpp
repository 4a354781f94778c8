#include "tree_writer.h"

#include <algorithm>

namespace xmap {
namespace {

// git orders tree entries by name, comparing a subtree's name as if it ended in '/'.
bool git_less(const TreeEntry& a, const TreeEntry& b) {
  size_t n = std::min(a.name.size(), b.name.size());
  int c = std::memcmp(a.name.data(), b.name.data(), n);
  if (c) return c < 0;
  auto at = [](const TreeEntry& e, size_t i) -> unsigned char {
    return i < e.name.size() ? static_cast<unsigned char>(e.name[i]) : e.is_tree() ? '/' : 0;
  };
  return at(a, n) < at(b, n);
}

// The edits below one directory, keyed by the next path component.
struct EditTree {
  std::map<std::string, EditTree> dirs;
  std::map<std::string, std::optional<Oid>> leaves;  // nullopt removes
};

Result<std::optional<Oid>> apply(git_repository* repo, PackWriter& pack,
                                 const std::optional<Oid>& base, const EditTree& edits,
                                 const std::string& where) {
  std::vector<TreeEntry> entries;
  if (base) {
    XMAP_ASSIGN(entries, read_tree(repo, *base));
  }
  std::map<std::string, TreeEntry> by_name;
  for (auto& e : entries) by_name.emplace(e.name, std::move(e));
  for (const auto& [name, sub] : edits.dirs) {
    std::optional<Oid> old;
    auto it = by_name.find(name);
    if (it != by_name.end()) {
      if (!it->second.is_tree()) return Error(Code::corruption, "'{}{}' is not a directory", where, name);
      old = it->second.id;
    }
    XMAP_ASSIGN(std::optional<Oid> fresh, apply(repo, pack, old, sub, where + name + "/"));
    if (fresh) by_name[name] = TreeEntry{name, 040000, *fresh};
    else by_name.erase(name);
  }
  for (const auto& [name, blob] : edits.leaves) {
    if (blob) by_name[name] = TreeEntry{name, 0100644, *blob};
    else by_name.erase(name);
  }
  if (by_name.empty()) return std::optional<Oid>();  // git keeps no empty directories
  std::vector<TreeEntry> out;
  out.reserve(by_name.size());
  for (auto& [_, e] : by_name) out.push_back(std::move(e));
  std::string data = serialize_tree(std::move(out));
  return std::optional<Oid>(pack.add(ObjectType::tree, data));
}

void diff_walk(git_repository* repo, EntryKind kind, int depth, const std::optional<Oid>& a,
               const std::optional<Oid>& b, std::vector<RawChange>& out, Status& status) {
  if (!status.ok() || a == b) return;
  std::vector<TreeEntry> ea, eb;
  if (a) {
    auto r = read_tree(repo, *a);
    if (!r.ok()) { status = r.status(); return; }
    ea = std::move(r.value());
  }
  if (b) {
    auto r = read_tree(repo, *b);
    if (!r.ok()) { status = r.status(); return; }
    eb = std::move(r.value());
  }
  // Merge-join by name: both are sorted in git order, which for same-kind names is byte order.
  size_t i = 0, j = 0;
  auto leaf = [&](const TreeEntry* x, const TreeEntry* y) {
    const TreeEntry& e = x ? *x : *y;
    auto id = Uuid::parse(e.name);
    if (!id || e.is_tree()) {
      status = Error(Code::corruption, "unexpected entry '{}' in the state tree", e.name);
      return;
    }
    out.push_back({kind, *id, x ? std::optional(x->id) : std::nullopt, y ? std::optional(y->id) : std::nullopt});
  };
  while ((i < ea.size() || j < eb.size()) && status.ok()) {
    const TreeEntry* x = i < ea.size() ? &ea[i] : nullptr;
    const TreeEntry* y = j < eb.size() ? &eb[j] : nullptr;
    int c = !x ? 1 : !y ? -1 : x->name.compare(y->name);
    if (c < 0) y = nullptr, ++i;
    else if (c > 0) x = nullptr, ++j;
    else ++i, ++j;
    if (x && y && x->id == y->id) continue;
    bool dir = depth > 0;
    if (dir) {
      diff_walk(repo, kind, depth - 1, x ? std::optional(x->id) : std::nullopt,
                y ? std::optional(y->id) : std::nullopt, out, status);
    } else {
      leaf(x, y);
    }
  }
}

}  // namespace

bool is_fanout_name(std::string_view name) {
  return name.size() == 2 && std::all_of(name.begin(), name.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
}

Result<std::vector<TreeEntry>> read_tree(git_repository* repo, const Oid& tree) {
  git::TreePtr t;
  git_oid g = git::to_git(tree);
  git_tree* raw = nullptr;
  XMAP_GIT(git_tree_lookup(&raw, repo, &g), fmt::format("unable to read tree {}", tree.hex()));
  t.reset(raw);
  size_t n = git_tree_entrycount(raw);
  std::vector<TreeEntry> out;
  out.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    const git_tree_entry* e = git_tree_entry_byindex(raw, i);
    uint32_t mode = static_cast<uint32_t>(git_tree_entry_filemode_raw(e));
    if (mode != 0100644 && mode != 040000)
      return Error(Code::corruption, "tree {} entry '{}' has mode {:o}", tree.hex(), git_tree_entry_name(e), mode);
    out.push_back({git_tree_entry_name(e), mode, git::from_git(*git_tree_entry_id(e))});
  }
  return out;
}

std::string serialize_tree(std::vector<TreeEntry> entries) {
  std::sort(entries.begin(), entries.end(), git_less);
  std::string out;
  out.reserve(entries.size() * 64);
  for (const auto& e : entries) {
    out += e.is_tree() ? "40000 " : "100644 ";
    out += e.name;
    out += '\0';
    out.append(reinterpret_cast<const char*>(e.id.bytes.data()), 20);
  }
  return out;
}

Result<Oid> edit_state_tree(git_repository* repo, PackWriter& pack, const Format& format,
                            const Oid& base, std::span<const StateEdit> edits,
                            const Summary& summary) {
  EditTree root;
  for (const StateEdit& e : edits) {
    std::string path = entry_path(format, e.kind, e.id);
    EditTree* at = &root;
    size_t pos = 0;
    for (size_t slash; (slash = path.find('/', pos)) != std::string::npos; pos = slash + 1)
      at = &at->dirs[path.substr(pos, slash - pos)];
    at->leaves[path.substr(pos)] = e.blob;
  }
  root.leaves["summary"] = pack.add(ObjectType::blob, summary.serialize());
  XMAP_ASSIGN(std::optional<Oid> tree, apply(repo, pack, base, root, ""));
  return *tree;  // never empty: it holds at least format and summary
}

namespace {

// Three-way merge of one nodes/ subtree (`depth` fan-out levels above the leaves). Sets
// `declined` where both sides changed one entry. New trees go to `trees`, to be written only
// when nothing was declined.
Result<std::optional<Oid>> merge3(git_repository* repo, std::vector<std::pair<Oid, std::string>>& trees, int depth,
                                  const std::optional<Oid>& b, const std::optional<Oid>& o, const std::optional<Oid>& t,
                                  bool& declined) {
  if (t == b) return o;
  if (o == b) return t;
  // Both changed it. The same change on both sides, a leaf, or a directory one side removed:
  // the general merge decides (and counts) those.
  if (o == t || depth == 0 || !o || !t) {
    declined = true;
    return std::optional<Oid>();
  }
  std::vector<TreeEntry> eb, eo, et;
  if (b) { XMAP_ASSIGN(eb, read_tree(repo, *b)); }
  XMAP_ASSIGN(eo, read_tree(repo, *o));
  XMAP_ASSIGN(et, read_tree(repo, *t));
  std::vector<TreeEntry> out;
  size_t i = 0, j = 0, k = 0;
  auto at = [](const std::vector<TreeEntry>& v, size_t n, const std::string& name) -> std::optional<Oid> {
    return n < v.size() && v[n].name == name ? std::optional(v[n].id) : std::nullopt;
  };
  while (i < eb.size() || j < eo.size() || k < et.size()) {
    // The smallest name of the three heads (git order is byte order for same-kind names).
    const std::string* name = nullptr;
    for (const auto* v : {&eb, &eo, &et}) {
      size_t n = v == &eb ? i : v == &eo ? j : k;
      if (n < v->size() && (!name || (*v)[n].name < *name)) name = &(*v)[n].name;
    }
    std::string nm = *name;
    std::optional<Oid> xb = at(eb, i, nm), xo = at(eo, j, nm), xt = at(et, k, nm);
    uint32_t mode = xo ? eo[j].mode : xt ? et[k].mode : eb[i].mode;
    if (xb) ++i;
    if (xo) ++j;
    if (xt) ++k;
    XMAP_ASSIGN(std::optional<Oid> m, merge3(repo, trees, depth - 1, xb, xo, xt, declined));
    if (declined) return std::optional<Oid>();
    if (m) out.push_back({nm, mode, *m});
  }
  if (out.empty()) return std::optional<Oid>();
  std::string data = serialize_tree(std::move(out));
  Oid id = hash_object(ObjectType::tree, data);
  trees.emplace_back(id, std::move(data));
  return std::optional(id);
}

}  // namespace

Result<std::optional<Oid>> add_only_merge_tree(git_repository* repo, PackWriter& pack, const Format& format,
                                               const Oid& base, const Oid& ours, const Oid& theirs,
                                               const Summary& summary) {
  XMAP_ASSIGN(auto rb, read_tree(repo, base));
  XMAP_ASSIGN(auto ro, read_tree(repo, ours));
  XMAP_ASSIGN(auto rt, read_tree(repo, theirs));
  auto find = [](const std::vector<TreeEntry>& es, std::string_view name) -> std::optional<Oid> {
    for (const auto& e : es)
      if (e.name == name) return e.id;
    return std::nullopt;
  };
  const std::string nodes = entry_dir(EntryKind::node);
  // Everything but nodes/ and summary must be the base's on both sides.
  std::vector<std::string> names;
  for (const auto* v : {&rb, &ro, &rt})
    for (const auto& e : *v) names.push_back(e.name);
  std::sort(names.begin(), names.end());
  names.erase(std::unique(names.begin(), names.end()), names.end());
  for (const std::string& n : names) {
    if (n == nodes || n == "summary") continue;
    if (find(ro, n) != find(rb, n) || find(rt, n) != find(rb, n)) return std::optional<Oid>();
  }
  bool declined = false;
  std::vector<std::pair<Oid, std::string>> trees;
  XMAP_ASSIGN(std::optional<Oid> merged, merge3(repo, trees, int(format.fanout) + 1, find(rb, nodes), find(ro, nodes),
                                                find(rt, nodes), declined));
  if (declined) return std::optional<Oid>();
  for (const auto& [id, data] : trees) pack.add(ObjectType::tree, data, id);
  std::vector<TreeEntry> root;
  for (const auto& e : ro) {
    if (e.name == nodes || e.name == "summary") continue;
    root.push_back(e);
  }
  if (merged) root.push_back({nodes, 040000, *merged});
  root.push_back({"summary", 0100644, pack.add(ObjectType::blob, summary.serialize())});
  return std::optional(pack.add(ObjectType::tree, serialize_tree(std::move(root))));
}

Status diff_state_trees(git_repository* repo, const Format& format, const Oid& a, const Oid& b,
                        std::vector<RawChange>& out) {
  if (a == b) return Status::Ok();
  XMAP_ASSIGN(auto ra, read_tree(repo, a));
  XMAP_ASSIGN(auto rb, read_tree(repo, b));
  auto find = [](const std::vector<TreeEntry>& es, std::string_view name) -> std::optional<Oid> {
    for (const auto& e : es)
      if (e.name == name && e.is_tree()) return e.id;
    return std::nullopt;
  };
  Status status;
  for (EntryKind k : kEntryKinds)
    diff_walk(repo, k, format.fanout, find(ra, entry_dir(k)), find(rb, entry_dir(k)), out, status);
  return status;
}

}  // namespace xmap
