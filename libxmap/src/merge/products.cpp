#include "xmap/merge/products.h"

#include <deque>
#include <map>

#include "xmap/model/codec.h"

namespace xmap {
namespace {

bool plain(unsigned char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == '_';
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// The ids a state's tree holds under any kind of entry.
Status collect_ids(const Repository& repo, const Oid& state, std::set<Uuid>& out) {
  for (EntryKind k : {EntryKind::node, EntryKind::superseded, EntryKind::tombstone})
    XMAP_TRY(repo.for_each(state, k, [&](const Uuid& id, const Oid&) {
      out.insert(id);
      return Status::Ok();
    }));
  return Status::Ok();
}

}  // namespace

std::string product_ref_component(std::string_view product) {
  if (product.empty()) return "%";
  std::string out;
  for (char ch : product) {
    auto c = static_cast<unsigned char>(ch);
    if (plain(c)) out += ch;
    else out += fmt::format("%{:02X}", c);
  }
  return out;
}

std::optional<std::string> product_from_ref_component(std::string_view s) {
  if (s == "%") return std::string();
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    auto c = static_cast<unsigned char>(s[i]);
    if (plain(c)) {
      out += s[i];
      continue;
    }
    if (c != '%' || i + 2 >= s.size()) return std::nullopt;
    int hi = hex_value(s[i + 1]), lo = hex_value(s[i + 2]);
    if (hi < 0 || lo < 0) return std::nullopt;
    auto byte = static_cast<unsigned char>(hi * 16 + lo);
    if (plain(byte)) return std::nullopt;  // not what product_ref_component writes
    out += static_cast<char>(byte);
    i += 2;
  }
  if (out.empty()) return std::nullopt;
  return out;
}

Result<Oid> substate(Repository& repo, WriteBatch& batch, const Oid& root_state, const Oid& state,
                     const std::set<Uuid>& seeds, std::set<Uuid>* members, Summary* summary_out) {
  std::set<Uuid> held;
  std::deque<Uuid> queue(seeds.begin(), seeds.end());
  std::vector<StateEdit> edits;
  Summary summary;
  while (!queue.empty()) {
    Uuid id = queue.front();
    queue.pop_front();
    if (held.count(id)) continue;
    std::vector<StateEdit> mine;
    for (EntryKind k : kEntryKinds) {
      XMAP_ASSIGN(auto blob, repo.entry(state, k, id));
      if (blob) mine.push_back(StateEdit{k, id, *blob});
    }
    if (mine.empty()) continue;  // not in this state: nothing to sell
    held.insert(id);
    for (const StateEdit& e : mine) {
      switch (e.kind) {
        case EntryKind::node: {
          XMAP_ASSIGN(Node n, repo.read_node(*e.blob));
          XMAP_ASSIGN(size_t size, repo.object_size(*e.blob));
          summary.nodes += 1;
          summary.edges += n.edges.size();
          summary.bytes += size;
          break;
        }
        case EntryKind::tombstone: {
          XMAP_ASSIGN(Tombstone t, repo.read_tombstone(*e.blob));
          XMAP_ASSIGN(size_t size, repo.object_size(*e.blob));
          summary.tombstones += 1;
          summary.bytes += size;
          if (t.superseded) queue.push_back(t.superseded->by);
          break;
        }
        case EntryKind::matches: {
          XMAP_ASSIGN(MatchList list, repo.read_matches(*e.blob));
          for (const Match& m : list.matches) queue.push_back(m.other);
          break;
        }
        case EntryKind::superseded:
        case EntryKind::memory:
          break;
      }
      edits.push_back(e);
    }
  }
  if (members) *members = held;
  if (summary_out) *summary_out = summary;
  return batch.edit_state(root_state, edits, summary);
}

Result<Oid> root_commit(const Repository& repo, const Oid& commit) {
  Oid at = commit;
  for (;;) {
    XMAP_ASSIGN(CommitInfo info, repo.read_commit(at));
    if (info.parents.empty()) return at;
    at = info.parents.front();
  }
}

Result<std::vector<PublishedProduct>> list_products(const Repository& repo, const std::string& prefix) {
  XMAP_ASSIGN(auto refs, repo.list_refs(prefix));
  std::vector<PublishedProduct> out;
  for (const auto& [ref, commit] : refs) {
    auto label = product_from_ref_component(std::string_view(ref).substr(prefix.size()));
    if (!label) continue;  // not one of ours (a nested prefix, say)
    XMAP_ASSIGN(CommitInfo info, repo.read_commit(commit));
    XMAP_ASSIGN(Summary s, repo.summary(info.tree));
    PublishedProduct p;
    p.product = *label;
    p.ref = ref;
    p.commit = commit;
    p.tree = info.tree;
    p.nodes = s.nodes;
    out.push_back(std::move(p));
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.product < b.product; });
  return out;
}

Result<std::vector<PublishedProduct>> publish_products(Repository& repo, const Oid& head, const ProductOf& product_of,
                                                       const PublishOptions& options) {
  XMAP_ASSIGN(Oid root, root_commit(repo, head));
  XMAP_ASSIGN(CommitInfo root_info, repo.read_commit(root));
  XMAP_ASSIGN(CommitInfo head_info, repo.read_commit(head));
  const Oid& state = head_info.tree;

  XMAP_ASSIGN(auto existing, list_products(repo, options.prefix));
  std::map<std::string, PublishedProduct> before;
  std::map<std::string, std::set<Uuid>> seeds;
  std::set<Uuid> sold_before;
  for (PublishedProduct& p : existing) {
    std::set<Uuid>& ids = seeds[p.product];
    XMAP_TRY(collect_ids(repo, p.tree, ids));
    sold_before.insert(ids.begin(), ids.end());
    before.emplace(p.product, std::move(p));
  }
  std::set<Uuid> with_content;
  for (EntryKind k : {EntryKind::node, EntryKind::superseded})
    XMAP_TRY(repo.for_each(state, k, [&](const Uuid& id, const Oid& blob) -> Status {
      XMAP_ASSIGN(Node n, repo.read_node(blob));
      seeds[product_of(n).value_or("")].insert(id);
      with_content.insert(id);
      return Status::Ok();
    }));
  XMAP_TRY(repo.for_each(state, EntryKind::tombstone, [&](const Uuid& id, const Oid&) {
    if (!with_content.count(id) && !sold_before.count(id)) seeds[""].insert(id);
    return Status::Ok();
  }));

  auto batch = repo.begin_write();
  std::vector<PublishedProduct> out;
  for (const auto& [product, ids] : seeds) {
    PublishedProduct p;
    p.product = product;
    p.ref = options.prefix + product_ref_component(product);
    std::set<Uuid> members;
    Summary s;
    XMAP_ASSIGN(p.tree, substate(repo, *batch, root_info.tree, state, ids, &members, &s));
    p.members = members.size();
    p.nodes = s.nodes;
    auto old = before.find(product);
    if (old != before.end() && old->second.tree == p.tree) {
      p.commit = old->second.commit;
      out.push_back(std::move(p));
      continue;
    }
    std::vector<Oid> parents{old != before.end() ? old->second.commit : root};
    std::string message = fmt::format("Product {}: {} nodes\n\nXmap-Product: {}\nXmap-Agent: {}\nXmap-From: {}\n",
                                      product.empty() ? "(none)" : product, s.nodes, product,
                                      options.author.name, head.hex());
    XMAP_ASSIGN(p.commit, batch->add_commit(p.tree, parents, options.author, options.author, message));
    p.changed = true;
    out.push_back(std::move(p));
  }
  XMAP_TRY(batch->flush());
  for (const PublishedProduct& p : out) {
    if (!p.changed) continue;
    auto old = before.find(p.product);
    std::optional<Oid> expected;
    if (old != before.end()) expected = old->second.commit;
    XMAP_TRY(repo.update_ref(p.ref, expected, p.commit, "xmap: publish product"));
  }
  return out;
}

}  // namespace xmap
