#include "xmap/merge/revert.h"

#include "xmap/merge/diff.h"

#include <algorithm>

namespace xmap {

Result<PatchResult> revert_patch(Repository& repo, const Oid& commit, const PatchOptions& options) {
  XMAP_ASSIGN(CommitInfo target, repo.read_commit(commit));
  if (target.parents.empty()) return Error(Code::invalid, "cannot revert the root commit {}", commit.short_hex());
  XMAP_ASSIGN(CommitInfo parent, repo.read_commit(target.parents[0]));
  XMAP_ASSIGN(NodeDiff d, diff_states(repo, parent.tree, target.tree));
  if (!d.deleted.empty() || !d.superseded.empty())
    return Error(Code::invalid,
                 "commit {} deleted or superseded {} node(s); deleted nodes never come back (tombstones are permanent so "
                 "that merges converge)",
                 commit.short_hex(), d.deleted.size() + d.superseded.size());
  XMAP_ASSIGN(Oid head, repo.head());
  XMAP_ASSIGN(CommitInfo current, repo.read_commit(head));
  // Nodes the commit recorded straight into superseded/ (a match line in the same patch) were
  // never live, so the node-level diff does not name them; they are inserted all the same.
  std::vector<Uuid> inserted = d.inserted;
  std::vector<RawChange> raw;
  XMAP_TRY(repo.diff_states(parent.tree, target.tree, raw));
  for (const RawChange& c : raw) {
    if (c.kind != EntryKind::superseded || c.old_blob || !c.new_blob) continue;
    XMAP_ASSIGN(auto before, repo.entry(parent.tree, EntryKind::node, c.id));
    if (!before) inserted.push_back(c.id);
  }
  std::sort(inserted.begin(), inserted.end());
  inserted.erase(std::unique(inserted.begin(), inserted.end()), inserted.end());
  PatchInput patch;
  for (const Uuid& id : inserted) {
    // Superseded since is still held (a lesser view of a place), so it goes too.
    XMAP_ASSIGN(auto live, repo.entry(current.tree, EntryKind::node, id));
    XMAP_ASSIGN(auto superseded, repo.entry(current.tree, EntryKind::superseded, id));
    if (live || superseded) patch.deletes.push_back({id, patch.deletes.size() + 1});
  }
  if (patch.deletes.empty())
    return Error(Code::invalid, "no node that commit {} inserted is still in the map; nothing to revert", commit.short_hex());
  PatchOptions o = options;
  std::string subject = o.subject;
  if (subject.empty()) subject = fmt::format("Revert \"{}\"", target.message.substr(0, target.message.find('\n')));
  o.subject = fmt::format("{}\n\nThis reverts commit {}.", subject, commit.hex());
  return record_patch(repo, patch, commit.short_hex(), o);
}

}  // namespace xmap
