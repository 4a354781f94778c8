// Node-level difference between two map states (the set difference of Section IV-D).
#pragma once

#include <vector>

#include "xmap/storage/repository.h"

namespace xmap {

struct NodeDiff {
  std::vector<Uuid> inserted;  // live in b, not in a
  std::vector<Uuid> deleted;   // live in a, gone from b without supersession
  struct Superseded { Uuid node, by; };
  std::vector<Superseded> superseded;  // live in a, superseded in b
};

// Costs O(change): equal subtrees are skipped. Every list is sorted by UUID.
Result<NodeDiff> diff_states(const Repository& repo, const Oid& a, const Oid& b);

}  // namespace xmap
