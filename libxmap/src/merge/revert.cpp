#include "xmap/merge/revert.h"

#include <unordered_set>

namespace xmap {

Result<PatchResult> revert_patch(Repository& repo, const Oid& commit, const PatchOptions& options) {
  XMAP_ASSIGN(CommitInfo target, repo.read_commit(commit));
  if (target.parents.empty()) return Error(Code::invalid, "cannot revert the root commit {}", commit.short_hex());
  XMAP_ASSIGN(CommitInfo parent, repo.read_commit(target.parents[0]));
  XMAP_ASSIGN(Oid head, repo.head());
  XMAP_ASSIGN(CommitInfo current, repo.read_commit(head));
  const Oid& now = current.tree;

  std::vector<RawChange> changes;
  XMAP_TRY(repo.diff_states(parent.tree, target.tree, changes));
  if (changes.empty()) return Error(Code::invalid, "commit {} changed no node; nothing to revert", commit.short_hex());

  XMAP_ASSIGN(Summary summary, repo.summary(now));
  std::vector<StateEdit> edits;
  std::unordered_set<Uuid, UuidHash> removed;  // live nodes the inverse takes away
  std::vector<Uuid> restored;
  size_t inserted = 0, deleted = 0;
  for (const RawChange& c : changes) {
    XMAP_ASSIGN(std::optional<Oid> at, repo.entry(now, c.kind, c.id));
    if (at != c.new_blob)
      return Error(Code::conflict, "{} {} changed after {}; revert the later patch first",
                   c.kind == EntryKind::node ? "node" : "tombstone of", c.id.to_string(), commit.short_hex());
    if (at) XMAP_TRY(account(repo, c.kind, *at, -1, summary));
    if (c.old_blob) XMAP_TRY(account(repo, c.kind, *c.old_blob, +1, summary));
    edits.push_back({c.kind, c.id, c.old_blob});
    if (c.kind == EntryKind::node) {
      if (c.new_blob && !c.old_blob) { removed.insert(c.id); ++deleted; }
      if (c.old_blob && !c.new_blob) { restored.push_back(c.id); ++inserted; }
    }
  }

  // Nodes are immutable and their edges point only at nodes that existed when they were
  // recorded, so only what came after the patch can depend on what it inserted.
  std::vector<RawChange> later;
  XMAP_TRY(repo.diff_states(target.tree, now, later));
  for (const RawChange& c : later) {
    if (!c.new_blob) continue;
    if (c.kind == EntryKind::node) {
      XMAP_ASSIGN(Node n, repo.read_node(*c.new_blob));
      for (const Edge& e : n.edges)
        if (removed.count(e.to))
          return Error(Code::conflict, "node {} (recorded after {}) has an edge to {}, which the revert removes",
                       n.id.to_string(), commit.short_hex(), e.to.to_string());
    } else {
      XMAP_ASSIGN(Tombstone t, repo.read_tombstone(*c.new_blob));
      if (t.superseded && removed.count(t.superseded->by))
        return Error(Code::conflict, "node {} is superseded by {}, which the revert removes", t.id.to_string(),
                     t.superseded->by.to_string());
    }
  }

  auto batch = repo.begin_write();
  XMAP_ASSIGN(Oid tree, batch->edit_state(now, edits, summary));
  std::string subject = options.subject;
  if (subject.empty()) {
    std::string old = target.message.substr(0, target.message.find('\n'));
    subject = fmt::format("Revert \"{}\"", old);
  }
  std::string message = patch_message(fmt::format("{}\n\nThis reverts commit {}.", subject, commit.hex()),
                                      options.agent, inserted, deleted);
  Oid parents[] = {head};
  XMAP_ASSIGN(CommitInfo made, commit_and_advance(repo, *batch, tree, parents, options, message));
  return PatchResult{std::move(made), inserted, deleted};
}

}  // namespace xmap
