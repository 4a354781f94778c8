// The patch inverse (Section III-E) as a new patch.
#pragma once

#include "xmap/storage/patch.h"

namespace xmap {

// Records on top of HEAD a patch that deletes the nodes `commit` inserted (against its first
// parent) and that are still live, so the live map is again what it was before `commit`.
// Deletions are tombstones, which never go away so that merges converge: a `commit` that
// deleted or superseded nodes cannot be inverted (Code::invalid), and neither can one that
// inserted nothing still live.
Result<PatchResult> revert_patch(Repository& repo, const Oid& commit, const PatchOptions& options);

}  // namespace xmap
