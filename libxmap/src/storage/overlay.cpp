#include "xmap/storage/overlay.h"

#include "xmap/model/codec.h"

namespace xmap {

Result<std::optional<Oid>> StateOverlay::in_base(EntryKind kind, const Uuid& id) const {
  Key key{kind, id};
  if (auto it = known_.find(key); it != known_.end()) return it->second;
  XMAP_ASSIGN(auto blob, repo_.entry(base_, kind, id));
  known_.emplace(key, blob);
  return blob;
}

Result<std::optional<Oid>> StateOverlay::get(EntryKind kind, const Uuid& id) const {
  if (auto it = edits_.find(Key{kind, id}); it != edits_.end()) return it->second;
  return in_base(kind, id);
}

// Like account() in patch.h, but remembers what it read, and takes blobs that are not yet in
// the object store from `data`.
Status StateOverlay::account(EntryKind kind, const Oid& blob, int sign, std::string_view data) {
  if (kind != EntryKind::node && kind != EntryKind::tombstone) return Status::Ok();
  auto it = stats_.find(blob);
  if (it == stats_.end()) {
    std::string read;
    if (data.empty()) {
      XMAP_ASSIGN(read, repo_.read_blob(blob));
      data = read;
    }
    BlobStats st{data.size(), 0};
    if (kind == EntryKind::node) {
      auto node = decode_node(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
      if (!node.ok()) return node.status().with_context(fmt::format("node blob {}: ", blob.hex()));
      st.edges = node->edges.size();
    }
    it = stats_.emplace(blob, st).first;
  }
  auto add = [sign](uint64_t& v, uint64_t amount) { v = sign > 0 ? v + amount : v - amount; };
  add(summary_.bytes, it->second.bytes);
  if (kind == EntryKind::node) {
    add(summary_.nodes, 1);
    add(summary_.edges, it->second.edges);
  } else {
    add(summary_.tombstones, 1);
  }
  return Status::Ok();
}

Status StateOverlay::set(EntryKind kind, const Uuid& id, std::optional<Oid> blob, std::string_view data) {
  XMAP_ASSIGN(auto old, get(kind, id));
  if (old == blob) return Status::Ok();
  if (old) XMAP_TRY(account(kind, *old, -1, {}));
  if (blob) XMAP_TRY(account(kind, *blob, +1, data));
  if (blob && kind == EntryKind::tombstone && !data.empty()) {
    auto t = decode_tombstone(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
    if (!t.ok()) return t.status();
    tombstones_.emplace(*blob, std::move(*t));
  }
  edits_[Key{kind, id}] = blob;
  return Status::Ok();
}

Status StateOverlay::assume(EntryKind kind, const Uuid& id, std::optional<Oid> blob, std::string_view data) {
  if (blob && !data.empty()) {
    // Prime the cache, so that moving the blob later needs no read; the summary the caller
    // passed in counts it already, so take it back out.
    XMAP_TRY(account(kind, *blob, +1, data));
    XMAP_TRY(account(kind, *blob, -1, data));
    if (kind == EntryKind::tombstone) {
      auto t = decode_tombstone(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
      if (!t.ok()) return t.status();
      tombstones_.emplace(*blob, std::move(*t));
    }
  }
  edits_[Key{kind, id}] = blob;
  return Status::Ok();
}

Result<std::optional<Oid>> StateOverlay::content(const Uuid& id) const {
  XMAP_ASSIGN(auto live, get(EntryKind::node, id));
  if (live) return live;
  return get(EntryKind::superseded, id);
}

Result<Tombstone> StateOverlay::read_tombstone(const Oid& blob) const {
  if (auto it = tombstones_.find(blob); it != tombstones_.end()) return it->second;
  XMAP_ASSIGN(Tombstone t, repo_.read_tombstone(blob));
  tombstones_.emplace(blob, t);
  return t;
}

Result<bool> StateOverlay::deleted(const Uuid& id) const {
  XMAP_ASSIGN(auto tomb, get(EntryKind::tombstone, id));
  if (!tomb) return false;
  XMAP_ASSIGN(Tombstone t, read_tombstone(*tomb));
  return !t.superseded;
}

Result<std::vector<StateEdit>> StateOverlay::edits() const {
  std::vector<StateEdit> out;
  out.reserve(edits_.size());
  for (const auto& [key, blob] : edits_) {
    XMAP_ASSIGN(auto was, in_base(key.first, key.second));
    if (was != blob) out.push_back({key.first, key.second, blob});
  }
  return out;
}

}  // namespace xmap
