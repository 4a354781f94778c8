#include "xmap/merge/merge.h"

#include <chrono>
#include <map>
#include <set>

#include "xmap/merge/diff.h"
#include "xmap/model/codec.h"

namespace xmap {
namespace {

using Key = std::pair<EntryKind, Uuid>;

Status check_same_format(const Repository& repo, const Oid& a, const Oid& b) {
  XMAP_ASSIGN(auto ra, repo.list_tree(a));
  XMAP_ASSIGN(auto rb, repo.list_tree(b));
  auto format_of = [](const std::vector<Repository::TreeItem>& items) -> std::optional<Oid> {
    for (const auto& i : items)
      if (i.name == "format") return i.id;
    return std::nullopt;
  };
  auto fa = format_of(ra), fb = format_of(rb);
  if (fa == fb) return Status::Ok();
  std::string detail;
  if (fa && fb) {
    auto ta = repo.read_blob(*fa), tb = repo.read_blob(*fb);
    if (ta.ok() && tb.ok()) {
      auto pa = Format::parse(*ta), pb = Format::parse(*tb);
      if (pa.ok() && pb.ok() && pa->choice != pb->choice)
        detail = fmt::format(" (one chooses by {}, the other by {})", choice_name(pa->choice), choice_name(pb->choice));
      else if (pa.ok() && pb.ok() && pa->fanout != pb->fanout)
        detail = fmt::format(" (fan-out {} and {})", pa->fanout, pb->fanout);
    }
  }
  return Error(Code::invalid, "the two maps have different formats{}", detail);
}

// Per-agent maxima of two path memories: the join of grow-only counters.
PathMemory join_memory(PathMemory a, const PathMemory& b) {
  for (const auto& [agent, n] : b.visits) {
    uint64_t& mine = a.visits[agent];
    mine = std::max(mine, n);
  }
  return a;
}

// Why a merge must be refused even though every step followed the rule: the integrity battery
// of Section IV-F, on what this merge changed.
Status check_decisions(const StateOverlay& state, const std::vector<Decision>& decisions) {
  for (const Decision& d : decisions) {
    if (!d.by) continue;
    XMAP_ASSIGN(auto live, state.get(EntryKind::node, d.id));
    if (live) return Error(Code::conflict, "node {} would be both live and superseded", d.id.to_string());
    // The chain of survivors must end at a live node, so the place keeps its coverage and the
    // neighbours of n- keep a node to attach to.
    Uuid at = *d.by;
    for (size_t steps = 0;; ++steps) {
      if (steps > decisions.size() + 1)
        return Error(Code::conflict, "the supersession chain of {} does not end", d.id.to_string());
      XMAP_ASSIGN(auto node, state.get(EntryKind::node, at));
      if (node) break;
      XMAP_ASSIGN(auto tomb, state.get(EntryKind::tombstone, at));
      if (!tomb)
        return Error(Code::conflict, "node {} would be superseded by {}, which the merged map does not hold",
                     d.id.to_string(), at.to_string());
      XMAP_ASSIGN(Tombstone t, state.read_tombstone(*tomb));
      if (!t.superseded)
        return Error(Code::conflict, "node {} would be superseded by {}, which is deleted", d.id.to_string(),
                     at.to_string());
      at = t.superseded->by;
    }
  }
  return Status::Ok();
}

Result<std::vector<Node>> load_nodes(const Repository& repo, const std::vector<std::pair<Uuid, Oid>>& ids) {
  std::vector<Node> out;
  out.reserve(ids.size());
  for (const auto& [id, blob] : ids) {
    XMAP_ASSIGN(Node n, repo.read_node(blob));
    out.push_back(std::move(n));
  }
  return out;
}

}  // namespace

Status check_choice(const Repository& repo, std::optional<Choice> choice) {
  if (choice && *choice != repo.format().choice)
    return Error(Code::invalid, "this map chooses by {} (fixed when it was made); a fleet must use one choice policy",
                 choice_name(repo.format().choice));
  return Status::Ok();
}

const char* merge_policy_name(MergePolicy p) { return p == MergePolicy::union_ ? "union" : "match"; }

Result<MergeOutcome> merge_states(Repository& repo, WriteBatch& batch, const Oid& base, const Oid& ours,
                                  const Oid& theirs, const MergeOptions& options) {
  const Choice choice = repo.format().choice;
  XMAP_TRY(check_choice(repo, options.choice));
  MergeOutcome out;
  if (ours == theirs) {
    out.tree = ours;
    return out;
  }
  // Γ∪ of two sides that only added nodes: nothing to join but the nodes, no deletion to
  // apply and no match to re-derive, so git's structural tree merge gives the same tree.
  if (options.policy == MergePolicy::union_ && options.tree_merge) {
    XMAP_ASSIGN(Summary sb, repo.summary(base));
    XMAP_ASSIGN(Summary so, repo.summary(ours));
    XMAP_ASSIGN(Summary st, repo.summary(theirs));
    if (st.tombstones == sb.tombstones && so.tombstones == sb.tombstones && st.nodes >= sb.nodes &&
        st.edges >= sb.edges && st.bytes >= sb.bytes) {
      Summary merged{so.nodes + (st.nodes - sb.nodes), so.edges + (st.edges - sb.edges), so.tombstones,
                     so.bytes + (st.bytes - sb.bytes)};
      XMAP_ASSIGN(std::optional<Oid> tree, batch.add_only_merge(base, ours, theirs, merged));
      if (tree) {
        out.tree = *tree;
        out.tree_merge = true;
        out.stats.inserted = st.nodes - sb.nodes;
        return out;
      }
    }
  }
  // Γ_M needs what we hold that the base does not (V); Γ∪ only what theirs changed, and looks
  // up the rest, which is cheaper than walking our side's changes (bench_merge).
  const bool need_ours = options.policy == MergePolicy::match;
  std::vector<RawChange> diff_ours, diff_theirs;
  if (need_ours) XMAP_TRY(repo.diff_states(base, ours, diff_ours));
  XMAP_TRY(repo.diff_states(base, theirs, diff_theirs));
  XMAP_ASSIGN(Summary summary, repo.summary(ours));
  StateOverlay state(repo, ours, summary);

  // What each side holds of an id that either changed, without a tree lookup: ours from its
  // diff, or else the base's value, which the other diff names.
  std::map<Key, const RawChange*> ours_changed, theirs_changed;
  for (const RawChange& c : diff_ours) {
    ours_changed.emplace(Key{c.kind, c.id}, &c);
    state.know(c.kind, c.id, c.new_blob);
  }
  for (const RawChange& c : diff_theirs) {
    theirs_changed.emplace(Key{c.kind, c.id}, &c);
    if (need_ours && !ours_changed.count(Key{c.kind, c.id})) state.know(c.kind, c.id, c.old_blob);
  }
  auto theirs_get = [&](EntryKind k, const Uuid& id) -> Result<std::optional<Oid>> {
    if (auto it = theirs_changed.find(Key{k, id}); it != theirs_changed.end()) return it->second->new_blob;
    if (auto it = ours_changed.find(Key{k, id}); it != ours_changed.end()) return it->second->old_blob;
    if (!need_ours) return repo.entry(base, k, id);  // theirs did not change it: the base's
    return state.original(k, id);
  };
  auto is_deletion = [&](const std::optional<Oid>& tomb) -> Result<bool> {
    if (!tomb) return false;
    XMAP_ASSIGN(Tombstone t, repo.read_tombstone(*tomb));
    return !t.superseded;
  };

  std::set<Uuid> theirs_ids;
  for (const RawChange& c : diff_theirs) theirs_ids.insert(c.id);

  Deriver derive(state, batch, choice);
  std::set<Uuid> affected;

  // 1. Deletions first, so that nothing below re-attaches a match to a deleted node.
  for (const Uuid& id : theirs_ids) {
    XMAP_ASSIGN(auto tomb, theirs_get(EntryKind::tombstone, id));
    XMAP_ASSIGN(bool theirs_deleted, is_deletion(tomb));
    if (!theirs_deleted) continue;
    XMAP_ASSIGN(bool ours_deleted, state.deleted(id));
    if (ours_deleted) continue;
    XMAP_ASSIGN(auto content, state.content(id));
    if (content) ++out.stats.deleted;
    XMAP_TRY(state.set(EntryKind::node, id, std::nullopt));
    XMAP_TRY(state.set(EntryKind::superseded, id, std::nullopt));
    XMAP_TRY(state.set(EntryKind::memory, id, std::nullopt));
    XMAP_TRY(state.set(EntryKind::tombstone, id, tomb));
    std::vector<Uuid> partners;
    XMAP_TRY(derive.forget(id, partners));
    affected.insert(partners.begin(), partners.end());
  }

  // 2. Content, matches and path memory of theirs, joined into ours.
  std::vector<std::pair<Uuid, Oid>> new_theirs;
  for (const Uuid& id : theirs_ids) {
    XMAP_ASSIGN(bool gone, state.deleted(id));
    if (gone) continue;
    XMAP_ASSIGN(auto t_node, theirs_get(EntryKind::node, id));
    XMAP_ASSIGN(auto t_sup, theirs_get(EntryKind::superseded, id));
    auto t_content = t_node ? t_node : t_sup;
    if (t_content) {
      XMAP_ASSIGN(auto o_content, state.content(id));
      if (o_content && *o_content != *t_content)
        return Error(Code::conflict, "node {} has different content in the two maps", id.to_string());
      if (!o_content) {
        XMAP_TRY(state.set(EntryKind::node, id, t_content));
        new_theirs.emplace_back(id, *t_content);
        affected.insert(id);
        ++out.stats.inserted;
      }
    }
    if (auto it = theirs_changed.find(Key{EntryKind::matches, id}); it != theirs_changed.end() && it->second->new_blob) {
      XMAP_ASSIGN(MatchList list, repo.read_matches(*it->second->new_blob));
      MatchList kept{id, {}};
      for (const Match& m : list.matches) {
        XMAP_ASSIGN(bool partner_gone, state.deleted(m.other));
        if (!partner_gone) kept.matches.push_back(m);
      }
      XMAP_TRY(derive.join_matches(id, kept));
      affected.insert(id);
    }
    if (auto it = theirs_changed.find(Key{EntryKind::memory, id}); it != theirs_changed.end() && it->second->new_blob) {
      XMAP_ASSIGN(PathMemory theirs_memory, repo.read_memory(*it->second->new_blob));
      XMAP_ASSIGN(auto mine, state.get(EntryKind::memory, id));
      PathMemory joined = theirs_memory;
      if (mine) {
        XMAP_ASSIGN(PathMemory ours_memory, repo.read_memory(*mine));
        joined = join_memory(ours_memory, theirs_memory);
      }
      std::string data = encode(joined);
      Oid blob = batch.add_blob(data);
      if (blob != mine) {
        XMAP_TRY(state.set(EntryKind::memory, id, blob));
        derive.set_visits(id, joined.total());
        affected.insert(id);
      }
    }
  }

  // 3. Γ_M: the localiser compares V (ours, not theirs) with U (theirs, not ours).
  if (options.policy == MergePolicy::match) {
    std::vector<std::pair<Uuid, Oid>> new_ours;
    std::set<Uuid> seen;
    for (const RawChange& c : diff_ours) {
      if ((c.kind != EntryKind::node && c.kind != EntryKind::superseded) || !c.new_blob) continue;
      if (!seen.insert(c.id).second) continue;
      XMAP_ASSIGN(bool gone, state.deleted(c.id));
      if (gone) continue;
      XMAP_ASSIGN(auto tn, theirs_get(EntryKind::node, c.id));
      XMAP_ASSIGN(auto ts, theirs_get(EntryKind::superseded, c.id));
      if (tn || ts) continue;  // both hold it: they met before
      new_ours.emplace_back(c.id, *c.new_blob);
    }
    if (!new_ours.empty() && !new_theirs.empty()) {
      auto t0 = std::chrono::steady_clock::now();
      XMAP_ASSIGN(std::vector<Node> v, load_nodes(repo, new_ours));
      XMAP_ASSIGN(std::vector<Node> u, load_nodes(repo, new_theirs));
      std::unique_ptr<Matcher> own;
      Matcher* matcher = options.matcher;
      if (!matcher) {
        own = make_descriptor_matcher();
        matcher = own.get();
      }
      MatcherStats ms;
      XMAP_ASSIGN(std::vector<MatchPair> pairs, matcher->match(v, u, &ms));
      for (const MatchPair& p : pairs) {
        XMAP_TRY(derive.add_match(v[p.a].id, u[p.b].id, p.score, p.inliers, p.pose));
        affected.insert(v[p.a].id);
        affected.insert(u[p.b].id);
        out.matches.push_back({v[p.a].id, u[p.b].id, p.score, p.inliers});
      }
      out.stats.compared = v.size() + u.size();
      out.stats.compared_ours = v.size();
      out.stats.compared_theirs = u.size();
      out.stats.candidates = ms.candidates;
      out.stats.matched = pairs.size();
      out.stats.match_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
  }

  // 4. Re-derive every node whose matches, γ or partners changed, and their partners.
  std::set<Uuid> todo = affected;
  for (const Uuid& id : affected) {
    XMAP_ASSIGN(MatchList* list, derive.matches(id));
    for (const Match& m : list->matches) todo.insert(m.other);
  }
  for (const Uuid& id : todo) XMAP_TRY(derive.rederive(id));
  XMAP_TRY(derive.flush());
  out.decisions = derive.decisions();
  for (const Decision& d : out.decisions) ++(d.by ? out.stats.superseded : out.stats.revived);
  XMAP_TRY(check_decisions(state, out.decisions));

  XMAP_ASSIGN(std::vector<StateEdit> edits, state.edits());
  if (edits.empty()) {
    out.tree = ours;
    return out;
  }
  XMAP_ASSIGN(out.tree, batch.edit_state(ours, edits, state.summary()));
  return out;
}

std::string merge_message(const MergeOutcome& o, const MergeOptions& options, const std::string& name) {
  std::string m = fmt::format("Merge {}\n\n", name);
  for (const MatchDecision& d : o.matches)
    m += fmt::format("match {} {} score {:.4f} inliers {}\n", d.ours.to_string(), d.theirs.to_string(), d.score,
                     d.inliers);
  for (const Decision& d : o.decisions) {
    if (d.by) m += fmt::format("supersede {} by {}\n", d.id.to_string(), d.by->to_string());
    else m += fmt::format("revive {}\n", d.id.to_string());
  }
  if (!o.matches.empty() || !o.decisions.empty()) m += "\n";
  m += fmt::format("Xmap-Agent: {}\nXmap-Policy: {}\n", options.commit.agent, merge_policy_name(options.policy));
  if (options.policy == MergePolicy::match)
    m += fmt::format("Xmap-Matched: {}\nXmap-Superseded: {}\n", o.stats.matched, o.stats.superseded);
  m += fmt::format("Xmap-Inserted: {}\nXmap-Deleted: {}\n", o.stats.inserted, o.stats.deleted);
  return m;
}

RecordedMerge parse_merge_message(std::string_view message) {
  RecordedMerge r;
  size_t pos = 0;
  while (pos < message.size()) {
    size_t nl = message.find('\n', pos);
    if (nl == std::string_view::npos) nl = message.size();
    std::string line(message.substr(pos, nl - pos));
    pos = nl + 1;
    char a[37] = {}, b[37] = {};
    float score = 0;
    unsigned inliers = 0;
    if (std::sscanf(line.c_str(), "match %36s %36s score %f inliers %u", a, b, &score, &inliers) == 4) {
      auto ua = Uuid::parse(a), ub = Uuid::parse(b);
      if (ua && ub) r.matches.push_back({*ua, *ub, score, inliers});
    } else if (std::sscanf(line.c_str(), "supersede %36s by %36s", a, b) == 2) {
      auto ua = Uuid::parse(a), ub = Uuid::parse(b);
      if (ua && ub) r.decisions.push_back({*ua, *ub});
    } else if (std::sscanf(line.c_str(), "revive %36s", a) == 1) {
      if (auto ua = Uuid::parse(a)) r.decisions.push_back({*ua, std::nullopt});
    }
  }
  return r;
}

Result<MergeResult> merge_into_head(Repository& repo, const Oid& theirs, const MergeOptions& options) {
  MergeResult result;
  XMAP_TRY(check_choice(repo, options.choice));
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
  std::string name = options.theirs_name.empty() ? theirs.short_hex() : options.theirs_name;
  if (!base) return Error(Code::invalid, "{} shares no history with this map (was it made with another format?)", name);
  XMAP_ASSIGN(CommitInfo base_commit, repo.read_commit(*base));
  XMAP_TRY(check_same_format(repo, our_commit.tree, their_commit.tree));
  if (*base == ours) {
    // Fast-forward: their history contains ours, so their state is the join.
    // What it brings, counted as a merge would: O(change).
    XMAP_ASSIGN(NodeDiff brought, diff_states(repo, our_commit.tree, their_commit.tree));
    result.stats.inserted = brought.inserted.size();
    result.stats.deleted = brought.deleted.size();
    result.stats.superseded = brought.superseded.size();
    XMAP_TRY(repo.update_head(ours, theirs, "xmap: fast-forward"));
    result.kind = MergeResult::Kind::fast_forward;
    result.head = their_commit;
    return result;
  }
  auto batch = repo.begin_write();
  XMAP_ASSIGN(MergeOutcome outcome, merge_states(repo, *batch, base_commit.tree, our_commit.tree,
                                                 their_commit.tree, options));
  Oid parents[] = {ours, theirs};
  XMAP_ASSIGN(result.head, commit_and_advance(repo, *batch, outcome.tree, parents, options.commit,
                                              merge_message(outcome, options, name)));
  result.kind = MergeResult::Kind::merged;
  result.stats = outcome.stats;
  result.matches = std::move(outcome.matches);
  result.decisions = std::move(outcome.decisions);
  return result;
}

}  // namespace xmap
