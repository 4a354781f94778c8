#include "xmap/storage/derive.h"

#include <algorithm>

#include "xmap/model/codec.h"

namespace xmap {

double intrinsic_value(const Node& node, Choice choice) {
  const char* key = choice == Choice::appearance ? "appearance" : "vo_inliers";
  auto it = node.quality.find(key);
  return it == node.quality.end() ? 0.0 : it->second;
}

Result<Rank> Deriver::rank(const Uuid& id) {
  if (auto it = ranks_.find(id); it != ranks_.end()) return it->second;
  Rank r{0, id};
  if (choice_ == Choice::memory) {
    XMAP_ASSIGN(auto blob, state_.get(EntryKind::memory, id));
    if (blob) {
      XMAP_ASSIGN(PathMemory m, state_.repo().read_memory(*blob));
      r.value = static_cast<double>(m.total());
    }
  } else {
    XMAP_ASSIGN(auto blob, state_.content(id));
    if (!blob) return Error(Code::corruption, "node {} has a match but no content", id.to_string());
    XMAP_ASSIGN(Node n, state_.repo().read_node(*blob));
    r.value = intrinsic_value(n, choice_);
  }
  ranks_.emplace(id, r);
  return r;
}

Result<MatchList*> Deriver::matches(const Uuid& id) {
  if (auto it = lists_.find(id); it != lists_.end()) return &it->second;
  MatchList list{id, {}};
  XMAP_ASSIGN(auto blob, state_.get(EntryKind::matches, id));
  if (blob) {
    XMAP_ASSIGN(list, state_.repo().read_matches(*blob));
  }
  return &lists_.emplace(id, std::move(list)).first->second;
}

namespace {

// Inserts `m` keeping the list sorted by partner; false when the partner is there already.
bool insert_match(MatchList& list, const Match& m) {
  auto it = std::lower_bound(list.matches.begin(), list.matches.end(), m.other,
                             [](const Match& x, const Uuid& o) { return x.other < o; });
  if (it != list.matches.end() && it->other == m.other) {
    // The same pair decided twice must give the same verdict; if two versions of the
    // matcher disagree, keep the smaller encoding so that the join stays commutative.
    if (!(*it == m) && encode(MatchList{list.id, {m}}) < encode(MatchList{list.id, {*it}})) {
      *it = m;
      return true;
    }
    return false;
  }
  list.matches.insert(it, m);
  return true;
}

}  // namespace

Status Deriver::add_match(const Uuid& a, const Uuid& b, float score, uint32_t inliers, const Pose& pose) {
  const Uuid& lo = std::min(a, b);
  const Uuid& hi = std::max(a, b);
  Match ab{hi, score, inliers, pose};
  XMAP_TRY(canonicalize_pose(ab.pose));
  Match ba{lo, score, inliers, inverse(ab.pose)};
  return add_oriented(lo, ab, hi, ba);
}

Status Deriver::add_oriented(const Uuid& a, const Match& ab, const Uuid& b, const Match& ba) {
  XMAP_ASSIGN(MatchList* la, matches(a));
  if (insert_match(*la, ab)) dirty_.insert(a);
  XMAP_ASSIGN(MatchList* lb, matches(b));
  if (insert_match(*lb, ba)) dirty_.insert(b);
  return Status::Ok();
}

Status Deriver::join_matches(const Uuid& id, const MatchList& other) {
  XMAP_ASSIGN(MatchList* list, matches(id));
  for (const Match& m : other.matches)
    if (insert_match(*list, m)) dirty_.insert(id);
  return Status::Ok();
}

Status Deriver::forget(const Uuid& id, std::vector<Uuid>& partners) {
  XMAP_ASSIGN(MatchList* list, matches(id));
  std::vector<Uuid> others;
  for (const Match& m : list->matches) others.push_back(m.other);
  if (!list->matches.empty()) {
    list->matches.clear();
    dirty_.insert(id);
  }
  for (const Uuid& o : others) {
    XMAP_ASSIGN(MatchList* ol, matches(o));
    auto& v = ol->matches;
    auto before = v.size();
    v.erase(std::remove_if(v.begin(), v.end(), [&](const Match& m) { return m.other == id; }), v.end());
    if (v.size() != before) dirty_.insert(o);
    partners.push_back(o);
  }
  return Status::Ok();
}

Status Deriver::rederive(const Uuid& id) {
  XMAP_ASSIGN(bool gone, state_.deleted(id));
  if (gone) return Status::Ok();
  XMAP_ASSIGN(auto content, state_.content(id));
  if (!content) return Status::Ok();
  XMAP_ASSIGN(Rank self, rank(id));
  XMAP_ASSIGN(MatchList* list, matches(id));
  const Match* best = nullptr;
  Rank best_rank;
  for (const Match& m : list->matches) {
    XMAP_ASSIGN(bool partner_gone, state_.deleted(m.other));
    if (partner_gone) continue;
    XMAP_ASSIGN(auto partner, state_.content(m.other));
    if (!partner) continue;
    XMAP_ASSIGN(Rank r, rank(m.other));
    if (r > self && (!best || r > best_rank)) {
      best = &m;
      best_rank = r;
    }
  }
  XMAP_ASSIGN(auto old_tomb, state_.get(EntryKind::tombstone, id));
  if (best) {
    // m.pose maps the survivor's frame into ours; the record wants ours in the survivor's.
    Tombstone t{id, Tombstone::Supersession{best->other, inverse(best->pose)}};
    std::string data = encode(t);
    Oid blob = batch_.add_blob(data);
    if (old_tomb != blob) decisions_.push_back({id, best->other});
    XMAP_TRY(state_.set(EntryKind::node, id, std::nullopt));
    XMAP_TRY(state_.set(EntryKind::superseded, id, content));
    return state_.set(EntryKind::tombstone, id, blob, data);
  }
  if (old_tomb) decisions_.push_back({id, std::nullopt});
  XMAP_TRY(state_.set(EntryKind::superseded, id, std::nullopt));
  XMAP_TRY(state_.set(EntryKind::tombstone, id, std::nullopt));
  return state_.set(EntryKind::node, id, content);
}

Status Deriver::flush() {
  for (const Uuid& id : dirty_) {
    const MatchList& list = lists_.at(id);
    if (list.matches.empty()) {
      XMAP_TRY(state_.set(EntryKind::matches, id, std::nullopt));
      continue;
    }
    XMAP_TRY(state_.set(EntryKind::matches, id, batch_.add_blob(encode(list))));
  }
  dirty_.clear();
  return Status::Ok();
}

}  // namespace xmap
