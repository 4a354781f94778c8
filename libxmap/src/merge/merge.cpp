#include "xmap/merge/merge.h"

#include <map>

namespace xmap {
namespace {

// Tombstones of one id from two robots join to the greater encoding, a fixed total order that
// makes the join commutative. The kind follows the magic and the id, so a supersession (which
// keeps where the node went) beats a plain deletion.
bool tombstone_less(const std::string& a, const std::string& b) { return a < b; }

Status check_same_format(const Repository& repo, const Oid& a, const Oid& b) {
  XMAP_ASSIGN(auto ra, repo.list_tree(a));
  XMAP_ASSIGN(auto rb, repo.list_tree(b));
  auto format_of = [](const std::vector<Repository::TreeItem>& items) -> std::optional<Oid> {
    for (const auto& i : items)
      if (i.name == "format") return i.id;
    return std::nullopt;
  };
  if (format_of(ra) != format_of(rb)) return Error(Code::invalid, "the two maps have different formats");
  return Status::Ok();
}

}  // namespace

const char* merge_policy_name(MergePolicy p) { return p == MergePolicy::union_ ? "union" : "match"; }

Result<Oid> union_states(Repository& repo, WriteBatch& batch, const Oid& base, const Oid& ours,
                         const Oid& theirs, MergeStats& stats) {
  std::vector<RawChange> changes;
  XMAP_TRY(repo.diff_states(base, theirs, changes));
  XMAP_ASSIGN(Summary summary, repo.summary(ours));
  std::map<std::pair<int, Uuid>, std::optional<Oid>> edits;
  auto edit = [&](EntryKind k, const Uuid& id, std::optional<Oid> blob) { edits[{int(k), id}] = blob; };

  for (const RawChange& c : changes) {
    if (!c.new_blob) continue;  // nothing leaves a grow-only state; removals are tombstones
    XMAP_ASSIGN(auto our_node, repo.entry(ours, EntryKind::node, c.id));
    XMAP_ASSIGN(auto our_tomb, repo.entry(ours, EntryKind::tombstone, c.id));
    if (c.kind == EntryKind::node) {
      if (our_tomb || our_node == c.new_blob) continue;
      if (our_node)
        return Error(Code::conflict, "node {} has different content in the two maps", c.id.to_string());
      XMAP_TRY(account(repo, EntryKind::node, *c.new_blob, +1, summary));
      edit(EntryKind::node, c.id, c.new_blob);
      ++stats.inserted;
      continue;
    }
    if (our_tomb == c.new_blob) continue;
    if (our_tomb) {
      XMAP_ASSIGN(std::string mine, repo.read_blob(*our_tomb));
      XMAP_ASSIGN(std::string theirs_blob, repo.read_blob(*c.new_blob));
      if (!tombstone_less(mine, theirs_blob)) continue;
      XMAP_TRY(account(repo, EntryKind::tombstone, *our_tomb, -1, summary));
    }
    if (our_node) {
      XMAP_TRY(account(repo, EntryKind::node, *our_node, -1, summary));
      edit(EntryKind::node, c.id, std::nullopt);
      ++stats.deleted;
    }
    XMAP_TRY(account(repo, EntryKind::tombstone, *c.new_blob, +1, summary));
    edit(EntryKind::tombstone, c.id, c.new_blob);
    ++stats.tombstones;
  }
  if (edits.empty()) return ours;
  std::vector<StateEdit> list;
  list.reserve(edits.size());
  for (auto& [key, blob] : edits) list.push_back({EntryKind(key.first), key.second, blob});
  return batch.edit_state(ours, list, summary);
}

Result<MergeOutcome> merge_states(Repository& repo, WriteBatch& batch, const Oid& base,
                                  const Oid& ours, const Oid& theirs, const MergeOptions& options) {
  if (options.policy != MergePolicy::union_)
    return Error(Code::invalid, "merge policy '{}' is not available yet", merge_policy_name(options.policy));
  MergeOutcome out;
  XMAP_ASSIGN(out.tree, union_states(repo, batch, base, ours, theirs, out.stats));
  return out;
}

Result<MergeResult> merge_into_head(Repository& repo, const Oid& theirs, const MergeOptions& options) {
  if (options.policy != MergePolicy::union_)
    return Error(Code::invalid, "merge policy '{}' is not available yet", merge_policy_name(options.policy));
  MergeResult result;
  XMAP_ASSIGN(Oid ours, repo.head());
  XMAP_ASSIGN(bool in_ours, repo.is_ancestor(theirs, ours));
  if (in_ours) {
    result.kind = MergeResult::Kind::up_to_date;
    XMAP_ASSIGN(result.head, repo.read_commit(ours));
    return result;
  }
  XMAP_ASSIGN(CommitInfo their_commit, repo.read_commit(theirs));
  XMAP_ASSIGN(CommitInfo our_commit, repo.read_commit(ours));
  XMAP_ASSIGN(auto base, repo.merge_base(ours, theirs));
  if (!base)
    return Error(Code::invalid, "{} shares no history with this map (was it made with another format?)",
                 options.theirs_name.empty() ? theirs.short_hex() : options.theirs_name);
  XMAP_ASSIGN(CommitInfo base_commit, repo.read_commit(*base));
  XMAP_TRY(check_same_format(repo, our_commit.tree, their_commit.tree));
  if (*base == ours) {
    // Fast-forward: their history contains ours, so their state is the union.
    XMAP_TRY(repo.update_head(ours, theirs, "xmap: fast-forward"));
    result.kind = MergeResult::Kind::fast_forward;
    result.head = their_commit;
    return result;
  }
  auto batch = repo.begin_write();
  XMAP_ASSIGN(MergeOutcome outcome, merge_states(repo, *batch, base_commit.tree, our_commit.tree,
                                                 their_commit.tree, options));
  result.stats = outcome.stats;
  const Oid& tree = outcome.tree;
  std::string name = options.theirs_name.empty() ? theirs.short_hex() : options.theirs_name;
  std::string message = fmt::format(
      "Merge {}\n\nXmap-Agent: {}\nXmap-Policy: {}\nXmap-Inserted: {}\nXmap-Deleted: {}\n", name,
      options.commit.agent, merge_policy_name(options.policy), result.stats.inserted, result.stats.deleted);
  Oid parents[] = {ours, theirs};
  XMAP_ASSIGN(result.head, commit_and_advance(repo, *batch, tree, parents, options.commit, message));
  result.kind = MergeResult::Kind::merged;
  return result;
}

}  // namespace xmap
