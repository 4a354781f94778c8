#include "xmap/storage/patch.h"

#include <unordered_map>
#include <unordered_set>

#include <map>
#include <set>

#include "xmap/model/codec.h"
#include "xmap/storage/derive.h"

namespace xmap {
namespace {

void add_signed(uint64_t& v, int sign, uint64_t amount) {
  v = sign > 0 ? v + amount : v - amount;
}

}  // namespace

std::string patch_message(std::string_view subject, std::string_view agent, size_t inserted,
                          size_t deleted) {
  return fmt::format("{}\n\nXmap-Agent: {}\nXmap-Inserted: {}\nXmap-Deleted: {}\n", subject, agent,
                     inserted, deleted);
}

Status account(const Repository& repo, EntryKind kind, const Oid& blob, int sign, Summary& s) {
  if (kind != EntryKind::node && kind != EntryKind::tombstone) return Status::Ok();
  XMAP_ASSIGN(std::string data, repo.read_blob(blob));
  std::span bytes(reinterpret_cast<const uint8_t*>(data.data()), data.size());
  add_signed(s.bytes, sign, data.size());
  if (kind == EntryKind::tombstone) {
    add_signed(s.tombstones, sign, 1);
    return Status::Ok();
  }
  auto node = decode_node(bytes);
  if (!node.ok()) return node.status().with_context(fmt::format("node blob {}: ", blob.hex()));
  add_signed(s.nodes, sign, 1);
  add_signed(s.edges, sign, node->edges.size());
  return Status::Ok();
}

Result<CommitInfo> commit_and_advance(Repository& repo, WriteBatch& batch, const Oid& tree,
                                      std::span<const Oid> parents, const PatchOptions& options,
                                      const std::string& message) {
  Signature sig{options.agent, options.agent + "@xmap", options.time, options.offset_minutes};
  XMAP_ASSIGN(Oid commit, batch.add_commit(tree, parents, sig, sig, message));
  XMAP_TRY(batch.flush());
  std::string subject = message.substr(0, message.find('\n'));
  XMAP_TRY(repo.update_head(parents[0], commit, "xmap: " + subject));
  return repo.read_commit(commit);
}

namespace {

Result<PatchResult> finish_patch(Repository& repo, WriteBatch& batch, const Oid& head, const Oid& base,
                                 const std::vector<StateEdit>& edits, const Summary& summary,
                                 const PatchInput& patch, const PatchOptions& options) {
  XMAP_ASSIGN(Oid tree, batch.edit_state(base, edits, summary));
  size_t n_ins = patch.inserts.size(), n_del = patch.deletes.size() + patch.tombstones.size();
  std::string subject = options.subject;
  if (subject.empty()) {
    subject = fmt::format("record {} inserted, {} deleted", n_ins, n_del);
    if (!patch.visits.empty()) subject += fmt::format(", {} visits", patch.visits.size());
    if (!patch.matches.empty()) subject += fmt::format(", {} matches", patch.matches.size());
  }
  Oid parents[] = {head};
  XMAP_ASSIGN(CommitInfo commit, commit_and_advance(repo, batch, tree, parents, options,
                                                    patch_message(subject, options.agent, n_ins, n_del)));
  return PatchResult{std::move(commit), n_ins, n_del};
}

}  // namespace

Result<PatchResult> record_patch(Repository& repo, const PatchInput& patch, std::string_view source,
                                 const PatchOptions& options) {
  if (patch.empty()) return Error(Code::invalid, "{}: nothing to record", source);
  if (!valid_agent_name(options.agent)) return Error(Code::invalid, "bad agent name '{}'", options.agent);
  XMAP_ASSIGN(Oid head, repo.head());
  XMAP_ASSIGN(CommitInfo parent, repo.read_commit(head));
  const Oid& base = parent.tree;
  XMAP_ASSIGN(Summary summary, repo.summary(base));

  auto at = [&](size_t line) { return fmt::format("{}:{}: ", source, line); };
  // What the base state holds of an id, looked up once.
  struct Held { std::optional<Oid> node, tomb; };
  std::unordered_map<Uuid, Held, UuidHash> held;
  auto lookup = [&](const Uuid& id) -> Result<Held> {
    auto it = held.find(id);
    if (it != held.end()) return it->second;
    XMAP_ASSIGN(auto node, repo.entry(base, EntryKind::node, id));
    XMAP_ASSIGN(auto tomb, repo.entry(base, EntryKind::tombstone, id));
    Held h{node, tomb};
    held.emplace(id, h);
    return h;
  };

  std::unordered_set<Uuid, UuidHash> inserted, deleted, buried;
  for (const auto& ins : patch.inserts) inserted.insert(ins.node.id);
  for (const auto& del : patch.deletes) deleted.insert(del.id);
  for (const auto& b : patch.tombstones) buried.insert(b.tombstone.id);

  std::vector<StateEdit> edits;
  edits.reserve(patch.inserts.size() + patch.deletes.size() + patch.tombstones.size());
  auto batch = repo.begin_write();
  // Blobs still in the batch that the derivation below may read (node content that match
  // lines may move, tombstones that say a node is deleted).
  const bool reads_back = !patch.matches.empty() || !patch.visits.empty();
  std::map<Oid, std::string> new_blobs;
  auto add_blob = [&](std::string data) {
    Oid id = batch->add_blob(data);
    if (reads_back) new_blobs.emplace(id, std::move(data));
    return id;
  };

  // A live node or a superseded one (a lesser view of a place) can be deleted; the deletion
  // tombstone replaces a supersession record.
  bool deletes_superseded = false;
  for (const auto& del : patch.deletes) {
    XMAP_ASSIGN(Held h, lookup(del.id));
    if (h.node) {
      XMAP_TRY(account(repo, EntryKind::node, *h.node, -1, summary).with_context(at(del.line)));
      edits.push_back({EntryKind::node, del.id, std::nullopt});
    } else {
      XMAP_ASSIGN(auto superseded, repo.entry(base, EntryKind::superseded, del.id));
      if (!superseded || !h.tomb)
        return Error(Code::invalid, "{}no node {} to delete{}", at(del.line), del.id.to_string(),
                     h.tomb ? " (it is already deleted)" : "");
      XMAP_TRY(account(repo, EntryKind::tombstone, *h.tomb, -1, summary).with_context(at(del.line)));
      edits.push_back({EntryKind::superseded, del.id, std::nullopt});
      deletes_superseded = true;
    }
    std::string blob = encode(Tombstone{del.id, std::nullopt});
    summary.bytes += blob.size();
    summary.tombstones += 1;
    edits.push_back({EntryKind::tombstone, del.id, add_blob(std::move(blob))});
  }

  // A target is live after the patch when the patch inserts it, or the base holds it live and
  // the patch does not delete it.
  auto live_after = [&](const Uuid& id) -> Result<bool> {
    if (inserted.count(id)) return true;
    if (deleted.count(id) || buried.count(id)) return false;
    XMAP_ASSIGN(Held h, lookup(id));
    return h.node.has_value();
  };

  for (const auto& b : patch.tombstones) {
    const Tombstone& t = b.tombstone;
    if (t.superseded)
      return Error(Code::invalid, "{}node {}: supersessions are decided by merges (xmap merge --policy match), not recorded",
                   at(b.line), t.id.to_string());
    XMAP_ASSIGN(Held h, lookup(t.id));
    if (h.node)
      return Error(Code::invalid, "{}node {} is live: delete it with {{\"delete\": ...}} instead", at(b.line),
                   t.id.to_string());
    if (h.tomb) return Error(Code::invalid, "{}node {} already has a tombstone", at(b.line), t.id.to_string());
    std::string blob = encode(t);
    summary.bytes += blob.size();
    summary.tombstones += 1;
    edits.push_back({EntryKind::tombstone, t.id, add_blob(std::move(blob))});
  }

  std::string buffer;
  for (const auto& ins : patch.inserts) {
    const Node& n = ins.node;
    XMAP_ASSIGN(Held h, lookup(n.id));
    if (h.node) return Error(Code::invalid, "{}node {} already exists", at(ins.line), n.id.to_string());
    if (h.tomb) {
      XMAP_ASSIGN(Tombstone t, repo.read_tombstone(*h.tomb));
      if (t.superseded)
        return Error(Code::invalid, "{}node {} already exists (superseded by {})", at(ins.line), n.id.to_string(),
                     t.superseded->by.to_string());
      return Error(Code::invalid, "{}node {} was deleted and cannot be recorded again", at(ins.line),
                   n.id.to_string());
    }
    // An edge may point at a node that is live after the patch, or one with a tombstone, which
    // the live map resolves (xmap-fsck(1)); never at an id the state does not know.
    for (const Edge& e : n.edges) {
      XMAP_ASSIGN(bool live, live_after(e.to));
      bool known = live || deleted.count(e.to) || buried.count(e.to);
      if (!known) {
        XMAP_ASSIGN(Held ht, lookup(e.to));
        known = ht.tomb.has_value();
      }
      if (!known)
        return Error(Code::invalid, "{}node {}: edge to missing node {}", at(ins.line), n.id.to_string(),
                     e.to.to_string());
    }
    buffer.clear();
    encode_to(n, buffer);
    if (buffer.size() > kMaxNodeBlob)
      return Error(Code::invalid, "{}node {} encodes to {} bytes, over the limit of {}", at(ins.line),
                   n.id.to_string(), buffer.size(), kMaxNodeBlob);
    summary.nodes += 1;
    summary.edges += n.edges.size();
    summary.bytes += buffer.size();
    Oid blob = batch->add_blob(buffer);
    if (reads_back) new_blobs.emplace(blob, buffer);
    edits.push_back({EntryKind::node, n.id, blob});
  }

  // Deleting a node that has matches, visiting one, or a match line changes what Γ_M derives
  // for it and its partners (derive.h).
  bool derive_needed = !patch.visits.empty() || !patch.matches.empty() || deletes_superseded;
  for (const auto& del : patch.deletes) {
    if (derive_needed) break;
    XMAP_ASSIGN(auto list, repo.entry(base, EntryKind::matches, del.id));
    XMAP_ASSIGN(auto memory, repo.entry(base, EntryKind::memory, del.id));
    derive_needed = list || memory;
  }
  if (!derive_needed) return finish_patch(repo, *batch, head, base, edits, summary, patch, options);
  StateOverlay state(repo, base, summary);
  for (const StateEdit& e : edits) {
    auto it = e.blob ? new_blobs.find(*e.blob) : new_blobs.end();
    XMAP_TRY(state.assume(e.kind, e.id, e.blob, it == new_blobs.end() ? std::string_view() : std::string_view(it->second)));
  }
  Deriver derive(state, *batch, repo.format().choice);
  for (const auto& ins : patch.inserts) derive.know(ins.node);
  std::set<Uuid> rederive;
  for (const auto& del : patch.deletes) {
    XMAP_ASSIGN(auto list, state.get(EntryKind::matches, del.id));
    XMAP_ASSIGN(auto memory, state.get(EntryKind::memory, del.id));
    if (memory) XMAP_TRY(state.set(EntryKind::memory, del.id, std::nullopt));
    if (!list) continue;
    std::vector<Uuid> partners;
    XMAP_TRY(derive.forget(del.id, partners));
    rederive.insert(partners.begin(), partners.end());
  }
  auto holds = [&](const Uuid& id, size_t line, const char* what) -> Status {
    XMAP_ASSIGN(auto content, state.content(id));
    XMAP_ASSIGN(bool gone, state.deleted(id));
    if (!content || gone)
      return Error(Code::invalid, "{}no node {} to {}{}", at(line), id.to_string(), what, gone ? " (it is deleted)" : "");
    return Status::Ok();
  };
  std::map<Uuid, std::map<std::string, uint64_t>> visits;
  for (const auto& v : patch.visits) {
    XMAP_TRY(holds(v.id, v.line, "visit"));
    const std::string& agent = v.agent.empty() ? options.agent : v.agent;
    if (!valid_agent_name(agent)) return Error(Code::invalid, "{}bad agent name '{}'", at(v.line), agent);
    visits[v.id][agent] += v.count;
  }
  for (const auto& [id, counts] : visits) {
    PathMemory memory{id, {}};
    XMAP_ASSIGN(auto blob, state.get(EntryKind::memory, id));
    if (blob) {
      XMAP_ASSIGN(memory, repo.read_memory(*blob));
    }
    for (const auto& [agent, n] : counts) memory.visits[agent] += n;
    XMAP_TRY(state.set(EntryKind::memory, id, batch->add_blob(encode(memory))));
    derive.set_visits(id, memory.total());
    rederive.insert(id);
  }
  for (const auto& m : patch.matches) {
    XMAP_TRY(holds(m.a, m.line, "match"));
    XMAP_TRY(holds(m.b, m.line, "match"));
    XMAP_TRY(derive.add_match(m.a, m.b, m.score, m.inliers, m.pose));
    rederive.insert(m.a);
    rederive.insert(m.b);
  }
  for (const Uuid& id : std::set<Uuid>(rederive)) {
    XMAP_ASSIGN(MatchList* list, derive.matches(id));
    for (const Match& m : list->matches) rederive.insert(m.other);
  }
  for (const Uuid& id : rederive) XMAP_TRY(derive.rederive(id));
  XMAP_TRY(derive.flush());
  XMAP_ASSIGN(edits, state.edits());
  return finish_patch(repo, *batch, head, base, edits, state.summary(), patch, options);
}

}  // namespace xmap
