// Patches (Section IV-C): sets of atomic insertions and deletions of nodes with their
// out-edges, each recorded as one commit on the current branch.
#pragma once

#include <span>
#include <string>

#include "xmap/model/jsonl.h"
#include "xmap/storage/repository.h"

namespace xmap {

struct PatchOptions {
  std::string subject;  // first line of the message; a default is made when empty
  std::string agent;    // the recording agent: author and Xmap-Agent trailer
  int64_t time = 0;     // commit time, unix seconds (the caller's clock)
  int offset_minutes = 0;
};

struct PatchResult {
  CommitInfo commit;
  size_t inserted = 0, deleted = 0;
};

// Records `patch` on top of HEAD as one commit, all or nothing. Invalid (naming the input line)
// when a node already exists or was deleted, a deleted node is not live, an edge points to a
// node that is not live after the patch, or the patch is empty. Not_fast_forward when HEAD moved.
Result<PatchResult> record_patch(Repository& repo, const PatchInput& patch, std::string_view source,
                                 const PatchOptions& options);

// The message of a patch commit: subject, blank line, Xmap-* trailers.
std::string patch_message(std::string_view subject, std::string_view agent, size_t inserted,
                          size_t deleted);

// Commits `tree` with `parents` (the first is HEAD) and moves HEAD there by compare-and-swap.
// Objects go through `batch`, which is flushed first.
Result<CommitInfo> commit_and_advance(Repository& repo, WriteBatch& batch, const Oid& tree,
                                      std::span<const Oid> parents, const PatchOptions& options,
                                      const std::string& message);

// How a blob changes the summary of a state when it enters (+1) or leaves (-1) it.
Status account(const Repository& repo, EntryKind kind, const Oid& blob, int sign, Summary& summary);

}  // namespace xmap
