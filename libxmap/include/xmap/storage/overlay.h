// A state being edited: the entries of a base state with pending changes on top, and the
// summary kept in step. Record and merge build their new state through one of these, and the
// Γ_M rule (derive.h) reads and writes through it.
#pragma once

#include <map>
#include <optional>
#include <vector>

#include "xmap/storage/repository.h"

namespace xmap {

class StateOverlay {
 public:
  StateOverlay(const Repository& repo, const Oid& base, Summary summary)
      : repo_(repo), base_(base), summary_(summary) {}

  // What the base state holds at (kind, id), when the caller already knows it (say from a
  // diff): saves the tree lookup.
  void know(EntryKind kind, const Uuid& id, std::optional<Oid> blob) {
    known_.emplace(Key{kind, id}, blob);
  }

  // The entry in the base state, whatever is pending.
  Result<std::optional<Oid>> original(EntryKind kind, const Uuid& id) const { return in_base(kind, id); }
  // The entry after the pending changes.
  Result<std::optional<Oid>> get(EntryKind kind, const Uuid& id) const;
  // Sets (or with nullopt removes) an entry, keeping the summary in step. A blob not yet in
  // the object store (still in a WriteBatch) must come with its `data`.
  Status set(EntryKind kind, const Uuid& id, std::optional<Oid> blob, std::string_view data = {});

  // Sets an entry the caller has already counted in the summary it passed in.
  // A blob not yet in the object store must come with its `data`.
  Status assume(EntryKind kind, const Uuid& id, std::optional<Oid> blob, std::string_view data = {});

  // The node content of `id` wherever it is (nodes/ or superseded/), nullopt when neither.
  Result<std::optional<Oid>> content(const Uuid& id) const;
  // A tombstone blob, including one set with its data and not yet in the object store.
  Result<Tombstone> read_tombstone(const Oid& blob) const;
  // Whether `id` carries a deletion tombstone (not a supersession).
  Result<bool> deleted(const Uuid& id) const;

  const Repository& repo() const { return repo_; }
  const Oid& base() const { return base_; }
  const Summary& summary() const { return summary_; }
  bool empty() const { return edits_.empty(); }
  // The pending changes, each id and kind once, entries equal to the base left out.
  Result<std::vector<StateEdit>> edits() const;

 private:
  using Key = std::pair<EntryKind, Uuid>;
  Result<std::optional<Oid>> in_base(EntryKind kind, const Uuid& id) const;
  struct BlobStats { uint64_t bytes = 0, edges = 0; };
  Status account(EntryKind kind, const Oid& blob, int sign, std::string_view data);

  const Repository& repo_;
  Oid base_;
  Summary summary_;
  mutable std::map<Key, std::optional<Oid>> known_;  // base entries looked up or told
  std::map<Key, std::optional<Oid>> edits_;
  mutable std::map<Oid, Tombstone> tombstones_;  // tombstone blobs read or set
  std::map<Oid, BlobStats> stats_;
};

}  // namespace xmap
