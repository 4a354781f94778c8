// libgit2 glue private to the storage module: RAII handles and error conversion.
#pragma once

#include <git2.h>

#include <memory>
#include <string>

#include "xmap/status.h"
#include "xmap/storage/repository.h"

namespace xmap::git {

// Initialises libgit2 once per process, with the options xmap relies on.
void ensure_init();

// The Status for a failed libgit2 call, with libgit2's own message.
Status error(int rc, std::string_view what);

#define XMAP_GIT(call, what)                          \
  do {                                                \
    int xmap_rc_ = (call);                            \
    if (xmap_rc_ < 0) return ::xmap::git::error(xmap_rc_, what); \
  } while (0)

template <typename T, void (*Free)(T*)>
struct Deleter {
  void operator()(T* p) const { Free(p); }
};
template <typename T, void (*Free)(T*)>
using Handle = std::unique_ptr<T, Deleter<T, Free>>;

using RepoPtr = Handle<git_repository, git_repository_free>;
using TreePtr = Handle<git_tree, git_tree_free>;
using CommitPtr = Handle<git_commit, git_commit_free>;
using BlobPtr = Handle<git_blob, git_blob_free>;
using RefPtr = Handle<git_reference, git_reference_free>;
using ObjectPtr = Handle<git_object, git_object_free>;
using OdbPtr = Handle<git_odb, git_odb_free>;
using OdbObjectPtr = Handle<git_odb_object, git_odb_object_free>;
using ConfigPtr = Handle<git_config, git_config_free>;
using RevwalkPtr = Handle<git_revwalk, git_revwalk_free>;

// Creates a bare repository with branch main at `path` (and its parents). Conflict when `path`
// is a git repository already.
Result<RepoPtr> create_bare(const std::string& path);

inline git_oid to_git(const Oid& o) {
  git_oid g;
  std::memcpy(g.id, o.bytes.data(), 20);
  return g;
}
inline Oid from_git(const git_oid& g) {
  Oid o;
  std::memcpy(o.bytes.data(), g.id, 20);
  return o;
}

}  // namespace xmap::git
