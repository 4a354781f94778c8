// Fetching from a peer with every received commit verified before any ref moves.
#pragma once

#include "xmap/storage/remote.h"

namespace xmap {

struct FetchReport {
  std::vector<std::pair<std::string, Oid>> branches;  // the peer's, as now in refs/remotes/NAME/
  std::string head_branch;                             // the peer's HEAD branch
  size_t commits = 0;                                  // new commits verified
  size_t objects = 0, bytes = 0;                       // received over the wire
  size_t pack_bytes = 0;                               // the packs as stored (TransferProgress)
};

// Fetches `url` into quarantine, verifies every new commit (verify_commit) against `format`,
// then moves the objects in and sets refs/remotes/REMOTE/*. On any refusal nothing of the
// repository at `git_dir` changes, and the error names the commit and object.
Result<FetchReport> fetch_verified(const std::string& git_dir, const Format& format, const std::string& url,
                                   const std::string& remote, const FetchOptions& options);

// Clones `url` into a new bare repository at `dir`: the peer's history as it is, verified, with
// `remote` (e.g. "origin") configured and the local main set to the peer's HEAD branch.
Result<FetchReport> clone_verified(const std::string& url, const std::string& dir, const std::string& remote,
                                   const FetchOptions& options);

}  // namespace xmap
