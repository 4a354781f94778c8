#include "xmap/merge/diff.h"

#include <algorithm>
#include <map>

namespace xmap {

Result<NodeDiff> diff_states(const Repository& repo, const Oid& a, const Oid& b) {
  std::vector<RawChange> raw;
  XMAP_TRY(repo.diff_states(a, b, raw));
  // Per id: was it live in a, is it live in b, and the tombstone it has in b.
  struct Change { bool was_live = false, is_live = false, touched_live = false; std::optional<Oid> tomb_b; bool tomb_changed = false; };
  std::map<Uuid, Change> changes;
  for (const RawChange& c : raw) {
    Change& ch = changes[c.id];
    if (c.kind == EntryKind::node) {
      ch.touched_live = true;
      ch.was_live = c.old_blob.has_value();
      ch.is_live = c.new_blob.has_value();
    } else if (c.kind == EntryKind::tombstone) {
      ch.tomb_changed = true;
      ch.tomb_b = c.new_blob;
    }  // superseded/, matches/ and memory/ say nothing more about the live map
  }
  NodeDiff out;
  for (auto& [id, ch] : changes) {
    if (!ch.touched_live) continue;  // tombstone-only change: the live map is the same
    if (!ch.was_live && ch.is_live) {
      out.inserted.push_back(id);
    } else if (ch.was_live && !ch.is_live) {
      std::optional<Oid> tomb = ch.tomb_b;
      if (!ch.tomb_changed) {
        XMAP_ASSIGN(tomb, repo.entry(b, EntryKind::tombstone, id));
      }
      std::optional<Uuid> by;
      if (tomb) {
        XMAP_ASSIGN(Tombstone t, repo.read_tombstone(*tomb));
        if (t.superseded) by = t.superseded->by;
      }
      if (by) out.superseded.push_back({id, *by});
      else out.deleted.push_back(id);
    } else if (ch.was_live && ch.is_live) {
      // Node blobs are immutable: a changed blob under one id is a replacement.
      out.deleted.push_back(id);
      out.inserted.push_back(id);
    }
  }
  return out;
}

}  // namespace xmap
