#include "xmap/storage/live.h"

#include <algorithm>
#include <functional>
#include <tuple>

#include "xmap/model/codec.h"

namespace xmap {
namespace {

// A supersession chain is at most as long as the nodes a state holds; this bounds a corrupt
// one (fsck reports the cycle).
constexpr size_t kMaxChain = size_t(1) << 20;

struct Resolved {
  Uuid live;
  Pose pose;  // pose of the start in the frame of `live`: p_live = pose · p_start
};

// Follows the supersession records from `start` to a live node; nullopt when the chain ends at
// a deleted node (or at an id the state does not hold).
Result<std::optional<Resolved>> resolve(const Repository& repo, const Oid& state, const Uuid& start) {
  Resolved r{start, Pose{}};
  for (size_t steps = 0; steps < kMaxChain; ++steps) {
    XMAP_ASSIGN(auto node, repo.entry(state, EntryKind::node, r.live));
    if (node) return std::optional(r);
    XMAP_ASSIGN(auto tomb, repo.entry(state, EntryKind::tombstone, r.live));
    if (!tomb) return std::optional<Resolved>();
    XMAP_ASSIGN(Tombstone t, repo.read_tombstone(*tomb));
    if (!t.superseded) return std::optional<Resolved>();
    r.pose = compose(t.superseded->pose, r.pose);  // p_by = S · p_cur = S · P · p_start
    r.live = t.superseded->by;
  }
  return Error(Code::corruption, "the supersession chain of {} does not end", start.to_string());
}

}  // namespace

Result<std::vector<LiveEdge>> live_edges(const Repository& repo, const Oid& state, const Uuid& id) {
  XMAP_ASSIGN(auto blob, repo.entry(state, EntryKind::node, id));
  if (!blob) return Error(Code::not_found, "node {} is not live", id.to_string());
  std::vector<LiveEdge> out;
  // `source` with pose Q in id's frame (p_id = Q · p_source): its edges, resolved.
  auto add_edges = [&](const Node& source, const Pose& q) -> Status {
    for (const Edge& e : source.edges) {
      XMAP_ASSIGN(auto r, resolve(repo, state, e.to));
      if (!r || r->live == id) continue;
      // p_id = Q · p_source = Q · E · p_target = Q · E · P⁻¹ · p_live
      Pose pose = compose(compose(q, e.pose), inverse(r->pose));
      XMAP_TRY(canonicalize_pose(pose));
      out.push_back({r->live, e.kind, pose, source.id, e.to});
    }
    return Status::Ok();
  };
  XMAP_ASSIGN(Node self, repo.read_node(*blob));
  XMAP_TRY(add_edges(self, Pose{}));
  // Nodes superseded into `id`: a supersession is always of a matched partner, so walk the
  // match lists from `id` down the supersession records that point back.
  std::vector<std::pair<Uuid, Pose>> todo{{id, Pose{}}};
  size_t visited = 0;
  while (!todo.empty()) {
    if (++visited > kMaxChain) return Error(Code::corruption, "the supersessions into {} do not end", id.to_string());
    auto [survivor, q] = todo.back();
    todo.pop_back();
    XMAP_ASSIGN(auto list_blob, repo.entry(state, EntryKind::matches, survivor));
    if (!list_blob) continue;
    XMAP_ASSIGN(MatchList list, repo.read_matches(*list_blob));
    for (const Match& m : list.matches) {
      XMAP_ASSIGN(auto tomb, repo.entry(state, EntryKind::tombstone, m.other));
      if (!tomb) continue;
      XMAP_ASSIGN(Tombstone t, repo.read_tombstone(*tomb));
      if (!t.superseded || t.superseded->by != survivor) continue;
      XMAP_ASSIGN(auto content, repo.entry(state, EntryKind::superseded, m.other));
      if (!content) continue;  // fsck: bad-superseded
      XMAP_ASSIGN(Node n, repo.read_node(*content));
      Pose qn = compose(q, t.superseded->pose);  // p_id = Q · p_survivor = Q · S · p_n
      XMAP_TRY(add_edges(n, qn));
      todo.emplace_back(m.other, qn);
    }
  }
  std::sort(out.begin(), out.end(), [](const LiveEdge& a, const LiveEdge& b) {
    return std::tie(a.to, a.kind, a.from, a.target) < std::tie(b.to, b.kind, b.from, b.target);
  });
  return out;
}

}  // namespace xmap
