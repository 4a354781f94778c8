#include "xmap/merge/fsck.h"

#include <algorithm>
#include <numeric>
#include <map>
#include <unordered_map>

#include "xmap/model/codec.h"
#include "xmap/storage/derive.h"

namespace xmap {
namespace {

struct UnionFind {
  std::vector<size_t> parent;
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  size_t find(size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(size_t a, size_t b) { parent[find(a)] = find(b); }
};

constexpr uint32_t kBlob = 0100644, kTree = 040000;

class Checker {
 public:
  Checker(const Repository& repo, FsckReport& report) : repo_(repo), report_(report) {}

  void problem(std::string id, std::string object, std::string message) {
    report_.problems.push_back({std::move(id), std::move(object), std::move(message)});
  }

  // Walks nodes/ or tombstones/, reporting every entry that a state may not hold and
  // collecting the well-placed leaves.
  Status walk(const Oid& tree, int depth, const std::string& where, EntryKind kind,
              std::vector<std::pair<Uuid, Oid>>& leaves) {
    XMAP_ASSIGN(auto entries, repo_.list_tree(tree));
    if (entries.empty()) problem("bad-path", where, "empty directory");
    for (const auto& e : entries) {
      std::string path = where + e.name;
      if (depth > 0) {
        if (!is_fanout_name(e.name)) { problem("bad-path", path, "not a fan-out directory"); continue; }
        if (e.mode != kTree) { problem("bad-mode", path, fmt::format("mode {:o}, want a directory", e.mode)); continue; }
        XMAP_TRY(walk(e.id, depth - 1, path + "/", kind, leaves));
        continue;
      }
      auto id = Uuid::parse(e.name);
      if (!id || id->to_string() != e.name) { problem("bad-path", path, "not a canonical UUID"); continue; }
      if (e.mode != kBlob) { problem("bad-mode", path, fmt::format("mode {:o}, want 100644", e.mode)); continue; }
      if (entry_path(repo_.format(), kind, *id) != path) {
        problem("path-mismatch", path, fmt::format("belongs at '{}'", entry_path(repo_.format(), kind, *id)));
        continue;
      }
      leaves.emplace_back(*id, e.id);
    }
    return Status::Ok();
  }

 private:
  const Repository& repo_;
  FsckReport& report_;
};

}  // namespace

Result<FsckReport> fsck_state(const Repository& repo, const Oid& state) {
  FsckReport report;
  Checker check(repo, report);
  const Format& format = repo.format();

  XMAP_ASSIGN(auto root, repo.list_tree(state));
  std::optional<Oid> format_blob, summary_blob, vocabulary_blob;
  std::map<EntryKind, Oid> dirs;
  for (const auto& e : root) {
    auto expect = [&](uint32_t mode, std::optional<Oid>& slot) {
      if (e.mode != mode) check.problem("bad-mode", e.name, fmt::format("mode {:o}", e.mode));
      else slot = e.id;
    };
    if (e.name == "format") expect(kBlob, format_blob);
    else if (e.name == "summary") expect(kBlob, summary_blob);
    else if (e.name == "vocabulary") expect(kBlob, vocabulary_blob);
    else if (auto kind = entry_kind_of_dir(e.name)) {
      std::optional<Oid> slot;
      expect(kTree, slot);
      if (slot) dirs[*kind] = *slot;
    } else check.problem("bad-path", e.name, "not part of an xmap state");
  }
  if (!format_blob) {
    check.problem("bad-format", "format", "missing");
  } else {
    XMAP_ASSIGN(std::string text, repo.read_blob(*format_blob));
    auto f = Format::parse(text);
    if (!f.ok()) check.problem("bad-format", "format", f.status().message());
    else if (!(*f == format)) check.problem("bad-format", "format", "differs from the repository's format");
  }
  if (vocabulary_blob != format.vocabulary)
    check.problem("bad-vocabulary", "vocabulary",
                  format.vocabulary ? (vocabulary_blob ? "is not the vocabulary the format names" : "missing")
                                    : "present, but the format names no vocabulary");
  std::optional<Summary> stored;
  if (!summary_blob) {
    check.problem("bad-summary", "summary", "missing");
  } else {
    XMAP_ASSIGN(std::string text, repo.read_blob(*summary_blob));
    auto s = Summary::parse(text);
    if (!s.ok()) check.problem("bad-summary", "summary", s.status().message());
    else stored = *s;
  }

  std::map<EntryKind, std::vector<std::pair<Uuid, Oid>>> leaves;
  for (const auto& [kind, tree] : dirs)
    XMAP_TRY(check.walk(tree, format.fanout, std::string(entry_dir(kind)) + "/", kind, leaves[kind]));
  const auto& node_leaves = leaves[EntryKind::node];
  const auto& tomb_leaves = leaves[EntryKind::tombstone];
  auto decode_problem = [](const Status& s, const char* otherwise) {
    return s.message().rfind("bad pose: ", 0) == 0 ? "bad-pose" : otherwise;
  };
  std::unordered_map<Uuid, double, UuidHash> value;  // γ of every node with content

  Summary counted;
  std::unordered_map<Uuid, size_t, UuidHash> index;  // live node -> position
  std::vector<std::pair<Uuid, std::vector<Uuid>>> nodes;
  for (const auto& [id, blob] : node_leaves) {
    std::string path = entry_path(format, EntryKind::node, id);
    XMAP_ASSIGN(std::string data, repo.read_blob(blob));
    counted.bytes += data.size();
    auto node = decode_node(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
    if (!node.ok()) {
      const std::string& m = node.status().message();
      check.problem(m.rfind("bad pose: ", 0) == 0 ? "bad-pose" : "bad-blob", path, m);
      continue;
    }
    if (encode(*node) != data) check.problem("noncanonical-blob", path, "re-encoding gives other bytes");
    if (node->id != id) {
      check.problem("path-mismatch", path, fmt::format("blob holds node {}", node->id.to_string()));
      continue;
    }
    counted.nodes += 1;
    counted.edges += node->edges.size();
    value[id] = intrinsic_value(*node, format.choice);
    std::vector<Uuid> targets;
    for (const Edge& e : node->edges) targets.push_back(e.to);
    index.emplace(id, nodes.size());
    nodes.emplace_back(id, std::move(targets));
  }

  std::unordered_map<Uuid, Tombstone, UuidHash> tombs;
  for (const auto& [id, blob] : tomb_leaves) {
    std::string path = entry_path(format, EntryKind::tombstone, id);
    XMAP_ASSIGN(std::string data, repo.read_blob(blob));
    counted.bytes += data.size();
    counted.tombstones += 1;
    auto t = decode_tombstone(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
    if (!t.ok()) {
      const std::string& m = t.status().message();
      check.problem(m.rfind("bad pose: ", 0) == 0 ? "bad-pose" : "bad-tombstone", path, m);
      continue;
    }
    if (encode(*t) != data) check.problem("noncanonical-blob", path, "re-encoding gives other bytes");
    if (t->id != id) {
      check.problem("path-mismatch", path, fmt::format("blob holds node {}", t->id.to_string()));
      continue;
    }
    if (index.count(id)) check.problem("live-and-tombstoned", path, "the node is also live");
    tombs.emplace(id, std::move(*t));
  }

  // Superseded content: one per supersession record, never live.
  std::unordered_map<Uuid, std::vector<Uuid>, UuidHash> sup_edges;  // out-edges of superseded nodes
  for (const auto& [id, blob] : leaves[EntryKind::superseded]) {
    std::string path = entry_path(format, EntryKind::superseded, id);
    XMAP_ASSIGN(std::string data, repo.read_blob(blob));
    auto node = decode_node(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
    if (!node.ok()) {
      check.problem(decode_problem(node.status(), "bad-blob"), path, node.status().message());
      continue;
    }
    if (encode(*node) != data) check.problem("noncanonical-blob", path, "re-encoding gives other bytes");
    if (node->id != id) {
      check.problem("path-mismatch", path, fmt::format("blob holds node {}", node->id.to_string()));
      continue;
    }
    if (index.count(id)) check.problem("live-and-tombstoned", path, "the node is also live");
    auto t = tombs.find(id);
    if (t == tombs.end() || !t->second.superseded)
      check.problem("bad-superseded", path, "superseded content without a supersession record");
    value[id] = intrinsic_value(*node, format.choice);
    auto& out = sup_edges[id];
    for (const Edge& e : node->edges) out.push_back(e.to);
  }
  for (const auto& [id, t] : tombs) {
    bool has_content = sup_edges.count(id) > 0;
    if (t.superseded && !has_content)
      check.problem("bad-tombstone", entry_path(format, EntryKind::tombstone, id),
                    "superseded, but superseded/ does not hold the node's content");
  }

  // Path memory: of nodes whose content the state holds.
  std::unordered_map<Uuid, uint64_t, UuidHash> visits;
  for (const auto& [id, blob] : leaves[EntryKind::memory]) {
    std::string path = entry_path(format, EntryKind::memory, id);
    XMAP_ASSIGN(std::string data, repo.read_blob(blob));
    auto m = decode_memory(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
    if (!m.ok()) { check.problem("bad-memory", path, m.status().message()); continue; }
    if (encode(*m) != data) check.problem("noncanonical-blob", path, "re-encoding gives other bytes");
    if (m->id != id) { check.problem("path-mismatch", path, fmt::format("blob is for {}", m->id.to_string())); continue; }
    if (!value.count(id)) check.problem("bad-memory", path, "path memory of a node whose content the state does not hold");
    visits[id] = m->total();
  }
  if (format.choice == Choice::memory)
    for (auto& [id, v] : value) v = visits.count(id) ? double(visits[id]) : 0.0;

  // Matches: symmetric, between nodes whose content the state holds.
  std::unordered_map<Uuid, MatchList, UuidHash> lists;
  for (const auto& [id, blob] : leaves[EntryKind::matches]) {
    std::string path = entry_path(format, EntryKind::matches, id);
    XMAP_ASSIGN(std::string data, repo.read_blob(blob));
    auto m = decode_matches(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
    if (!m.ok()) { check.problem(decode_problem(m.status(), "bad-matches"), path, m.status().message()); continue; }
    if (encode(*m) != data) check.problem("noncanonical-blob", path, "re-encoding gives other bytes");
    if (m->id != id) { check.problem("path-mismatch", path, fmt::format("blob is for {}", m->id.to_string())); continue; }
    lists.emplace(id, std::move(*m));
  }
  for (const auto& [id, list] : lists) {
    std::string path = entry_path(format, EntryKind::matches, id);
    if (!value.count(id)) check.problem("bad-matches", path, "matches of a node whose content the state does not hold");
    for (const Match& m : list.matches) {
      if (!value.count(m.other)) {
        check.problem("bad-matches", path, fmt::format("match with {}, whose content the state does not hold", m.other.to_string()));
        continue;
      }
      auto back = lists.find(m.other);
      const Match* x = nullptr;
      if (back != lists.end())
        for (const Match& y : back->second.matches)
          if (y.other == id) x = &y;
      if (!x) {
        check.problem("asymmetric-match", path, fmt::format("{} does not list this node", m.other.to_string()));
      } else if (id < m.other && (x->score != m.score || x->inliers != m.inliers || !(x->pose == inverse(m.pose)))) {
        // One verdict, seen from both ends: the same score and inliers, inverse poses.
        check.problem("asymmetric-match", path,
                      fmt::format("{} lists this node with another score, inliers or a pose that is not the inverse",
                                  m.other.to_string()));
      }
    }
  }

  // The Γ_M rule (derive.h): n is superseded iff a node it matches ranks higher, and its record
  // names the highest. A state that says otherwise did not come from the rule.
  auto rank = [&](const Uuid& id) { return std::make_pair(value[id], id); };
  for (const auto& [id, v] : value) {
    auto t = tombs.find(id);
    if (t != tombs.end() && !t->second.superseded) continue;
    std::optional<std::pair<double, Uuid>> best;
    if (auto l = lists.find(id); l != lists.end())
      for (const Match& m : l->second.matches) {
        if (!value.count(m.other)) continue;
        auto r = rank(m.other);
        if (r > rank(id) && (!best || r > *best)) best = r;
      }
    bool superseded = t != tombs.end();
    EntryKind where = superseded ? EntryKind::tombstone : index.count(id) ? EntryKind::node : EntryKind::superseded;
    std::string path = entry_path(format, where, id);
    if (best && !superseded)
      check.problem("wrong-survivor", path, fmt::format("live, but it matches {}, which γ ranks higher", best->second.to_string()));
    else if (!best && superseded)
      check.problem("wrong-survivor", path, "superseded, but no node it matches ranks higher");
    else if (best && superseded && t->second.superseded->by != best->second)
      check.problem("wrong-survivor", path, fmt::format("superseded by {}, but γ ranks {} highest",
                                                        t->second.superseded->by.to_string(), best->second.to_string()));
    else if (best && superseded) {
      // The record's pose is the inverse of this node's match pose for the survivor, as the
      // rule writes it (p_by = pose · p_id).
      const Match* m = nullptr;
      for (const Match& y : lists[id].matches)
        if (y.other == best->second) m = &y;
      if (m && !(inverse(m->pose) == t->second.superseded->pose))
        check.problem("bad-tombstone", path,
                      fmt::format("the pose of the supersession is not {}'s match pose for this node",
                                  best->second.to_string()));
    }
  }

  // Every supersession chain ends at a live node, without cycles. Resolves an id to the live
  // node it stands for now, or nullopt (deleted, or broken chain: reported once per tombstone).
  auto resolve = [&](Uuid id) -> std::optional<Uuid> {
    for (size_t steps = 0; steps <= tombs.size(); ++steps) {
      if (index.count(id)) return id;
      auto it = tombs.find(id);
      if (it == tombs.end() || !it->second.superseded) return std::nullopt;
      id = it->second.superseded->by;
    }
    return std::nullopt;
  };
  for (const auto& [id, t] : tombs) {
    if (!t.superseded) continue;
    std::string path = entry_path(format, EntryKind::tombstone, id);
    Uuid at = t.superseded->by;
    size_t steps = 0;
    while (!index.count(at) && steps <= tombs.size()) {
      auto it = tombs.find(at);
      if (it == tombs.end()) {
        check.problem("bad-tombstone", path, fmt::format("superseded by {}, which this state does not hold", at.to_string()));
        break;
      }
      if (!it->second.superseded) break;  // the survivor was deleted later: the place is gone
      at = it->second.superseded->by;
      ++steps;
    }
    if (steps > tombs.size()) check.problem("supersession-cycle", path, "supersession chain never reaches a live node");
  }

  UnionFind uf(nodes.size());
  for (size_t i = 0; i < nodes.size(); ++i) {
    for (const Uuid& to : nodes[i].second) {
      if (index.count(to)) { uf.unite(i, index[to]); continue; }
      if (!tombs.count(to)) {  // a frontier: the node is part of a map held only in part
        ++report.frontier_edges;
        continue;
      }
      if (auto now = resolve(to)) uf.unite(i, index[*now]);
    }
  }
  // n+ keeps connectivity with every neighbour of n-: the live map re-attaches n-'s out-edges
  // to the node its chain ends at.
  for (const auto& [id, targets] : sup_edges) {
    auto from = resolve(id);
    if (!from) continue;  // a broken chain, reported above
    for (const Uuid& to : targets) {
      if (!index.count(to) && !tombs.count(to)) {
        ++report.frontier_edges;
        continue;
      }
      if (auto now = resolve(to)) uf.unite(index[*from], index[*now]);
    }
  }
  for (size_t i = 0; i < nodes.size(); ++i)
    if (uf.find(i) == i) ++report.components;

  if (stored && !(*stored == counted))
    check.problem("bad-summary", "summary",
                  fmt::format("says {} nodes, {} edges, {} tombstones, {} bytes; the state holds {}, {}, {}, {}",
                              stored->nodes, stored->edges, stored->tombstones, stored->bytes, counted.nodes,
                              counted.edges, counted.tombstones, counted.bytes));
  report.nodes = counted.nodes;
  report.tombstones = counted.tombstones;
  return report;
}

}  // namespace xmap
