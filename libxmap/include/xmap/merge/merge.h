// Merging divergent map states (Section IV-D). A state is a grow-only pair of sets: nodes
// ever inserted and tombstones; the live map is the nodes minus the tombstoned. Merging is
// their union, which is commutative, associative and idempotent, so every robot reaches the
// same state whatever the order of trades.
#pragma once

#include "xmap/storage/patch.h"

namespace xmap {

enum class MergePolicy { union_, match };

const char* merge_policy_name(MergePolicy p);

struct MergeStats {
  size_t inserted = 0;  // nodes that became live in ours
  size_t deleted = 0;   // live nodes of ours that became tombstoned
  size_t tombstones = 0;  // tombstones taken from theirs
};

// Γ∪ on trees: `ours` joined with what `theirs` added since `base`. Both must have evolved from
// `base` by xmap's own operations (which only add nodes and tombstones). Conflict when one id
// holds different node content on the two sides. New objects go into `batch`.
Result<Oid> union_states(Repository& repo, WriteBatch& batch, const Oid& base, const Oid& ours,
                         const Oid& theirs, MergeStats& stats);

struct MergeOptions {
  MergePolicy policy = MergePolicy::union_;
  PatchOptions commit;   // agent and time of the merge commit
  std::string theirs_name;  // for the message, e.g. "robot2/main"
};

// The merged state of two states with merge base `base` (all three trees), under
// `options.policy`, without committing: what merge_into_head commits, and what the git merge
// strategy git-merge-xmap writes to git's index. New objects go into `batch`.
struct MergeOutcome {
  Oid tree;
  MergeStats stats;
};
Result<MergeOutcome> merge_states(Repository& repo, WriteBatch& batch, const Oid& base,
                                  const Oid& ours, const Oid& theirs, const MergeOptions& options);

struct MergeResult {
  enum class Kind { up_to_date, fast_forward, merged } kind = Kind::up_to_date;
  CommitInfo head;  // the branch's commit afterwards
  MergeStats stats;
};

// Merges commit `theirs` into the current branch. Up to date when `theirs` is already in its
// history (re-merging is a no-op); a fast-forward when the branch is in `theirs`' history;
// otherwise a merge commit with parents (ours, theirs) whose tree is the union. Invalid when the
// two maps have different formats or no common history.
Result<MergeResult> merge_into_head(Repository& repo, const Oid& theirs, const MergeOptions& options);

}  // namespace xmap
