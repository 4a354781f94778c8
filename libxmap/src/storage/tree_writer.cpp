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
