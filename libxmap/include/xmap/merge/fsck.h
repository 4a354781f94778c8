// The integrity battery (Section IV-F): what must hold of every map state.
#pragma once

#include <string>
#include <vector>

#include "xmap/storage/repository.h"

namespace xmap {

struct FsckProblem {
  std::string id;      // stable: bad-format, bad-path, bad-mode, bad-blob, noncanonical-blob,
                       // path-mismatch, bad-pose, dangling-edge, live-and-tombstoned,
                       // bad-tombstone, supersession-cycle, bad-summary, bad-superseded,
                       // bad-matches, asymmetric-match, bad-memory, wrong-survivor
  std::string object;  // the path in the state, or the state id
  std::string message;
};

struct FsckReport {
  std::vector<FsckProblem> problems;
  size_t components = 0;  // connected components of the live map (reported, not a problem)
  size_t nodes = 0, tombstones = 0;
  // Edges to nodes the state does not hold (reported, not a problem): a robot that bought some
  // products of a map holds part of it (xmap-market(1)); the rest arrives with later purchases.
  size_t frontier_edges = 0;
  bool ok() const { return problems.empty(); }
};

// Checks the state tree `state` of `repo` completely. A problem in the map is a finding, not an
// error; the Status fails only when the repository cannot be read at all.
Result<FsckReport> fsck_state(const Repository& repo, const Oid& state);

}  // namespace xmap
