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

Status diff_state_trees(git_repository* repo, const Format& format, const Oid& a, const Oid& b,
                        std::vector<RawChange>& out);


}  // namespace xmap
