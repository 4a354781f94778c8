// Reading and rewriting the state tree without libgit2's whole-tree walks.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "git.h"
#include "pack_writer.h"

namespace xmap {

struct TreeEntry {
  std::string name;
  uint32_t mode;  // 0100644 or 040000
  Oid id;
  bool is_tree() const { return mode == 040000; }
};

// Entries of a tree object as stored. Corruption on modes a state may not hold.
Result<std::vector<TreeEntry>> read_tree(git_repository* repo, const Oid& tree);
// The canonical tree object for `entries` (sorted here in git's order).
std::string serialize_tree(std::vector<TreeEntry> entries);

// Builds the new root tree from `base` with edits applied under the fan-out of `format`;
// new trees and the summary blob go into `pack`.
Result<Oid> edit_state_tree(git_repository* repo, PackWriter& pack, const Format& format,
                            const Oid& base, std::span<const StateEdit> edits,
                            const Summary& summary);

// The three-way merge of states in which, since `base`, both sides only added nodes (every
// directory but nodes/ is the base's on both sides, and format too): nodes/ merged as git
// merges trees, reusing each side's subtrees where the other did not change them, with
// `summary` as the new summary. nullopt when that does not hold, or when both sides changed
// one entry (the caller's general merge decides those).
Result<std::optional<Oid>> add_only_merge_tree(git_repository* repo, PackWriter& pack, const Format& format,
                                               const Oid& base, const Oid& ours, const Oid& theirs,
                                               const Summary& summary);

Status diff_state_trees(git_repository* repo, const Format& format, const Oid& a, const Oid& b,
                        std::vector<RawChange>& out);


}  // namespace xmap
