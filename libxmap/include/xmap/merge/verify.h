// What a received commit must satisfy before any ref points at it: the checks of xmap-fsck(1)
// restricted to what the commit changed, so that verifying costs O(change).
#pragma once

#include <functional>
#include <unordered_set>

#include "xmap/storage/repository.h"

namespace xmap {

struct VerifyLimits {
  size_t max_blob = 64u << 20;   // bytes of one node or tombstone blob
  size_t max_tree_entries = 1u << 16;
};

// Verifies `commit` of `view` (a quarantine view: our objects plus the received ones) against
// the format `ours`. Trees and blobs for which `trusted` is true (already in our repository, or
// verified earlier in this fetch: they are added to `verified`) are not re-read. Code::invalid,
// naming the commit, path and object, when anything is not what xmap writes: a path, mode,
// name or order a state may not hold, a non-canonical or oversized blob, NaN or non-unit poses,
// a supersession to an id the state does not hold (edges may: frontier edges), a node both live and tombstoned,
// another format, or a summary that does not add up.
Status verify_commit(const Repository& view, const Oid& commit, const Format& ours,
                     const std::function<bool(const Oid&)>& trusted, std::unordered_set<std::string>& verified,
                     const VerifyLimits& limits = {});

}  // namespace xmap
