// Merging divergent map states (Section IV-D). A state is a grow-only pair of sets: nodes
// ever inserted and tombstones; the live map is the nodes minus the tombstoned. Merging is
// their union, which is commutative, associative and idempotent, so every robot reaches the
// same state whatever the order of trades.
#pragma once

#include "xmap/merge/matcher.h"
#include "xmap/storage/derive.h"
#include "xmap/storage/patch.h"

namespace xmap {

enum class MergePolicy { union_, match };

const char* merge_policy_name(MergePolicy p);

struct MergeStats {
  size_t inserted = 0;    // nodes of theirs new to ours
  size_t deleted = 0;     // nodes of ours that theirs deleted
  size_t compared = 0;    // nodes of each side the localiser compared (V and U)
  size_t compared_ours = 0, compared_theirs = 0;  // of those, V (left-hand side) and U (right)
  size_t candidates = 0;  // pairs appearance proposed
  size_t matched = 0;     // pairs geometry accepted
  size_t superseded = 0;  // nodes that left the live map for a better match
  size_t revived = 0;     // superseded nodes live again (their survivor went, or γ changed)
  double match_seconds = 0;
};

// One accepted pair and what the choice policy made of it.
struct MatchDecision {
  Uuid ours, theirs;
  float score = 0;
  uint32_t inliers = 0;
};

struct MergeOptions {
  MergePolicy policy = MergePolicy::match;
  // The choice policy the caller expects; the repository's format fixes it, and a different
  // one is refused (robots choosing differently would diverge). nullopt: the format's.
  std::optional<Choice> choice;
  PatchOptions commit;      // agent and time of the merge commit
  std::string theirs_name;  // for the message, e.g. "robot2/main"
  Matcher* matcher = nullptr;  // the localiser; nullptr: the descriptor matcher
  // Γ∪ of two sides that only added nodes merges the trees as git does (WriteBatch::
  // add_only_merge); tests turn it off to check that it gives the general merge's tree.
  bool tree_merge = true;
};

// The merged state of two states with merge base `base` (all three trees), under
// `options.policy`, without committing: what merge_into_head commits, and what the git merge
// strategy git-merge-xmap writes to git's index. New objects go into `batch`.
//
// Γ∪ joins what each side holds: nodes, deletions, matches and path memory. Γ_M then compares
// the nodes that each side holds and the other does not (V and U) with the localiser, adds the
// accepted pairs, and re-derives which nodes are superseded (derive.h). Conflict when one id
// holds different content on the two sides; Invalid when the formats differ.
struct MergeOutcome {
  Oid tree;
  MergeStats stats;
  std::vector<MatchDecision> matches;
  std::vector<Decision> decisions;  // superseded (by) or revived nodes
  bool tree_merge = false;          // made by Γ∪'s structural fast path
};
// Refuses a choice policy other than the map's (Code::invalid): robots choosing differently
// would diverge. nullopt: the map's.
Status check_choice(const Repository& repo, std::optional<Choice> choice);

Result<MergeOutcome> merge_states(Repository& repo, WriteBatch& batch, const Oid& base,
                                  const Oid& ours, const Oid& theirs, const MergeOptions& options);

// The merge commit's message: subject, one line per decision, Xmap-* trailers.
std::string merge_message(const MergeOutcome& outcome, const MergeOptions& options, const std::string& name);

// The decisions a merge commit recorded, parsed back from its message.
struct RecordedMerge {
  std::vector<MatchDecision> matches;
  std::vector<Decision> decisions;
};
RecordedMerge parse_merge_message(std::string_view message);

struct MergeResult {
  enum class Kind { up_to_date, fast_forward, merged } kind = Kind::up_to_date;
  CommitInfo head;  // the branch's commit afterwards
  MergeStats stats;
  std::vector<MatchDecision> matches;
  std::vector<Decision> decisions;
};

// Merges commit `theirs` into the current branch. Up to date when `theirs` is already in its
// history (re-merging is a no-op); a fast-forward when the branch is in `theirs`' history;
// otherwise a merge commit with parents (ours, theirs) whose tree is the union. Invalid when the
// two maps have different formats or no common history.
Result<MergeResult> merge_into_head(Repository& repo, const Oid& theirs, const MergeOptions& options);

}  // namespace xmap
