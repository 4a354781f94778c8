// The patch inverse (Section III-E) as a new patch.
#pragma once

#include "xmap/storage/patch.h"

namespace xmap {

// Records on top of HEAD the inverse of `commit` against its first parent: the entries it
// changed return to what they were. Conflict when a later patch changed one of them again, or
// depends on a node the inverse removes (an edge or supersession into it), naming the node.
Result<PatchResult> revert_patch(Repository& repo, const Oid& commit, const PatchOptions& options);

}  // namespace xmap
