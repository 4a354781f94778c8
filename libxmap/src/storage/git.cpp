#include "git.h"

#include <mutex>

namespace xmap::git {

void ensure_init() {
  static std::once_flag once;
  std::call_once(once, [] {
    git_libgit2_init();
    // Refs and their logs are fsynced, as git's core.fsync does; objects go into packs that
    // the pack writer fsyncs itself.
    git_libgit2_opts(GIT_OPT_ENABLE_FSYNC_GITDIR, 1);
    // We validate every object we write ourselves; re-reading each referenced object's header
    // on creation costs ten times the write.
    git_libgit2_opts(GIT_OPT_ENABLE_STRICT_OBJECT_CREATION, 0);
    // The fan-out trees (256 entries, ~7 KB) exceed libgit2's 4 KiB tree cache, so every path
    // lookup unpacked and re-hashed them. As git does, objects are not re-hashed on every read:
    // received packs are hashed by the indexer, and fsck checks the rest.
    git_libgit2_opts(GIT_OPT_SET_CACHE_OBJECT_LIMIT, GIT_OBJECT_TREE, size_t(1) << 20);
    git_libgit2_opts(GIT_OPT_ENABLE_STRICT_HASH_VERIFICATION, 0);
  });
}

Status error(int rc, std::string_view what) {
  const git_error* e = git_error_last();
  std::string msg = e && e->message ? e->message : "unknown libgit2 error";
  Code code = Code::io;
  switch (rc) {
    case GIT_ENOTFOUND: code = Code::not_found; break;
    case GIT_ELOCKED: code = Code::locked; break;
    case GIT_EMODIFIED: code = Code::not_fast_forward; break;
    case GIT_EEXISTS: code = Code::conflict; break;
    case GIT_EINVALIDSPEC: case GIT_EAMBIGUOUS: code = Code::not_found; break;
    default: break;
  }
  return Status(code, fmt::format("{}: {}", what, msg));
}

Result<RepoPtr> create_bare(const std::string& path) {
  ensure_init();
  git_repository* probe = nullptr;
  if (git_repository_open_ext(&probe, path.c_str(), GIT_REPOSITORY_OPEN_NO_SEARCH, nullptr) == 0) {
    git_repository_free(probe);
    return Error(Code::conflict, "'{}' is already a git repository", path);
  }
  git_repository_init_options opts = GIT_REPOSITORY_INIT_OPTIONS_INIT;
  opts.flags = GIT_REPOSITORY_INIT_BARE | GIT_REPOSITORY_INIT_MKPATH;
  opts.initial_head = "main";
  git_repository* raw = nullptr;
  XMAP_GIT(git_repository_init_ext(&raw, path.c_str(), &opts), fmt::format("unable to create '{}'", path));
  return RepoPtr(raw);
}

}  // namespace xmap::git
