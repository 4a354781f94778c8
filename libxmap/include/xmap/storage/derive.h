// The Γ_M rule as a function of the state, so that it converges (doc/merge-design.md):
//
//   a node n is superseded iff some node m it matches, not deleted, ranks higher under γ;
//   its tombstone names the highest such m.
//
// γ is a strict total order: the choice policy's value, then the UUID. Matches are a grow-only
// set stored with both nodes (matches/), path memory a grow-only counter per agent (memory/).
// Whenever one of those, a deletion or a node's content changes, the nodes concerned are
// re-derived here, and record, merge and delete all go through it.
#pragma once

#include <compare>
#include <map>
#include <set>

#include "xmap/storage/overlay.h"

namespace xmap {

// A node's place in γ's order.
struct Rank {
  double value = 0;
  Uuid id;
  auto operator<=>(const Rank&) const = default;
};

// The γ value of a node's content under a choice that needs no counters: the node's recorded
// "vo_inliers" (inliers) or "appearance" quality figure, 0 when absent.
double intrinsic_value(const Node& node, Choice choice);

// What re-deriving changed, for the merge commit's record.
struct Decision {
  Uuid id;
  std::optional<Uuid> by;  // superseded by (nullopt: live again)
};

class Deriver {
 public:
  Deriver(StateOverlay& state, WriteBatch& batch, Choice choice)
      : state_(state), batch_(batch), choice_(choice) {}

  Result<Rank> rank(const Uuid& id);
  // The content of a node not yet in the object store (recorded in the same patch).
  void know(const Node& node) {
    if (choice_ != Choice::memory) ranks_[node.id] = Rank{intrinsic_value(node, choice_), node.id};
  }
  // Path memory of `id` changed to `total` visits (its blob may not be readable yet).
  void set_visits(const Uuid& id, uint64_t total) {
    if (choice_ == Choice::memory) ranks_[id] = Rank{static_cast<double>(total), id};
  }

  // The match list of `id` as it stands (an empty one when it has none).
  Result<MatchList*> matches(const Uuid& id);
  // Records that `a` and `b` match; `pose` is the greater id's pose in the smaller's frame
  // (MatchPair::pose). A no-op when known.
  Status add_match(const Uuid& a, const Uuid& b, float score, uint32_t inliers, const Pose& pose);
  // Joins another state's list of `id` into ours (union by partner).
  Status join_matches(const Uuid& id, const MatchList& other);
  // Drops a deleted node from its partners' lists and its own; appends the partners.
  Status forget(const Uuid& id, std::vector<Uuid>& partners);

  // Moves `id` between nodes/ and superseded/ and writes or removes its supersession record,
  // as the rule says. Deleted and unknown ids are left alone.
  Status rederive(const Uuid& id);
  // Writes every changed match list into the state. Call once, after the last change.
  Status flush();

  const std::vector<Decision>& decisions() const { return decisions_; }

 private:
  Status add_oriented(const Uuid& a, const Match& ab, const Uuid& b, const Match& ba);

  StateOverlay& state_;
  WriteBatch& batch_;
  Choice choice_;
  std::map<Uuid, Rank> ranks_;
  std::map<Uuid, MatchList> lists_;
  std::set<Uuid> dirty_;
  std::vector<Decision> decisions_;
};

}  // namespace xmap
