// Peers over real git transports (local paths, file://, git://, ssh) through libgit2, with
// every received object held in quarantine until the caller has verified it.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "xmap/storage/repository.h"

namespace xmap {

struct TransferProgress {
  size_t total_objects = 0, received_objects = 0, indexed_objects = 0;
  size_t received_bytes = 0;  // everything the peer sent, as libgit2 counts it
  // The packs received, as stored (a thin pack completed with its bases). Unlike
  // received_bytes, which includes progress messages git sends on a timer, this repeats exactly
  // for the same objects from the same peer.
  size_t pack_bytes = 0;
};

struct FetchOptions {
  // Called as objects arrive (from libgit2's transfer callback); may be empty.
  std::function<void(const TransferProgress&)> progress;
  // The peer's refs to fetch ("refs/xmap/products/BROAD%2F03"), instead of its branches; each
  // then appears among branches() by its name without "refs/" ("xmap/products/BROAD%2F03").
  // Refs the peer does not have are not fetched (Code::not_found when it has none of them).
  std::vector<std::string> refs;
  // Called for every new commit, in the quarantine's view, after xmap's own checks and before
  // anything is accepted (fetch_verified): e.g. its signature. A failure refuses the fetch.
  std::function<Status(const Repository& view, const Oid& commit)> check_commit;
};

// A fetch whose objects sit in a scratch repository beside the real one (its object store
// borrows the real one's through alternates, so negotiation sends our commits as haves and only
// new objects travel). Nothing of the real repository changes until accept(); destroying an
// unaccepted Quarantine removes everything it received.
class Quarantine {
 public:
  // Fetches the branches of `url` into quarantine. `repo_git_dir` is the real repository.
  static Result<std::unique_ptr<Quarantine>> fetch(const std::string& repo_git_dir, const std::string& url,
                                                   const FetchOptions& options);
  virtual ~Quarantine() = default;

  // The peer's branches as fetched: ("main", commit).
  virtual const std::vector<std::pair<std::string, Oid>>& branches() const = 0;
  // The peer's HEAD branch name when it advertised one ("main" otherwise).
  virtual const std::string& head_branch() const = 0;
  virtual const TransferProgress& stats() const = 0;
  // A repository view of quarantine: the real repository's objects plus the received ones.
  // Code::not_repository when the peer holds no xmap state.
  virtual Result<Repository> open_view() const = 0;
  // Commits reachable from the fetched branches that the real repository does not hold,
  // parents before children.
  virtual Result<std::vector<Oid>> new_commits() const = 0;
  // Whether the real repository already holds an object (so it was verified when it came in).
  virtual bool known(const Oid& id) const = 0;

  // Moves the received packs into the real repository (fsynced) and sets
  // refs/remotes/REMOTE/BRANCH to the fetched branches; with an empty `remote` (a peer named
  // by path or URL) only FETCH_HEAD, at the peer's HEAD branch.
  virtual Status accept(const std::string& remote) = 0;
};

// Remote configuration, as git keeps it (remote.NAME.url and the default fetch refspec).
Status remote_add(const std::string& git_dir, const std::string& name, const std::string& url);
Status remote_remove(const std::string& git_dir, const std::string& name);
Result<std::vector<std::pair<std::string, std::string>>> remote_list(const std::string& git_dir);
// NAME's url, or NAME itself when it is no configured remote (a path or URL).
Result<std::string> remote_url(const std::string& git_dir, const std::string& name);
// Whether NAME is a configured remote.
Result<bool> is_remote(const std::string& git_dir, const std::string& name);

// Pushes local `branch` to the peer's branch of the same name without forcing: Code::
// not_fast_forward when the peer has moved on (fetch and merge first).
Status push_branch(const std::string& git_dir, const std::string& url, const std::string& branch,
                   const FetchOptions& options);

// Points refs/heads/BRANCH of the repository at `git_dir` to `commit` (creating it).
Status set_branch(const std::string& git_dir, const std::string& branch, const Oid& commit);

// Creates an empty bare git repository (no xmap state yet) at `path`, for clone.
Status init_bare(const std::string& path);

}  // namespace xmap
