// An xmap repository: a standard git repository (bare by default) whose commits are patches and
// whose trees are map states (xmap-format(5)). Only this module touches libgit2.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "xmap/model/node.h"
#include "xmap/status.h"

namespace xmap {

struct Oid {
  std::array<uint8_t, 20> bytes{};
  static std::optional<Oid> parse(std::string_view hex);
  std::string hex() const;
  std::string short_hex(size_t n = 12) const { return hex().substr(0, n); }
  auto operator<=>(const Oid&) const = default;
  bool operator==(const Oid&) const = default;
};

// Γ_M's choice policy γ (Section IV-E): which of two matching nodes survives. Part of the
// format, since every robot of a fleet must choose alike or their maps diverge.
enum class Choice { inliers, appearance, memory };
const char* choice_name(Choice c);
std::optional<Choice> parse_choice(std::string_view name);

// Fixed when the repository is created; stored in the `format` blob of every state.
struct Format {
  int version = 1;
  int fanout = 2;  // directory levels above each node blob, 0..3
  Choice choice = Choice::inliers;
  // The localiser's, when the fleet has one: the feature extractor and its parameters
  // ("orb features=1000 ..."), and the git blob id of the place vocabulary, which the state
  // tree holds at `vocabulary`. A fleet shares both; maps made with others do not merge.
  std::string features;
  std::optional<Oid> vocabulary;
  std::string serialize() const;
  static Result<Format> parse(std::string_view text);
  bool operator==(const Format&) const = default;
};

// Derived counts kept in the `summary` blob so that stats cost O(1).
struct Summary {
  uint64_t nodes = 0, edges = 0, tombstones = 0, bytes = 0;
  std::string serialize() const;
  static Result<Summary> parse(std::string_view text);
  bool operator==(const Summary&) const = default;
};

struct Signature {
  std::string name, email;
  int64_t time = 0;        // unix seconds
  int offset_minutes = 0;  // east of UTC
};

struct CommitInfo {
  Oid id;
  std::vector<Oid> parents;
  Oid tree;  // the state id
  Signature author, committer;
  std::string message;
  // Trailer value of the message ("Xmap-Inserted" -> "3"), empty when absent.
  std::string trailer(std::string_view key) const;
};

// Where a path sits in the state tree: live nodes, tombstones (deleted or superseded),
// the content of superseded nodes, match lists and path memory, one directory each.
enum class EntryKind { node, tombstone, superseded, matches, memory };
inline constexpr EntryKind kEntryKinds[] = {EntryKind::node, EntryKind::tombstone, EntryKind::superseded,
                                            EntryKind::matches, EntryKind::memory};
// "nodes", "tombstones", "superseded", "matches", "memory".
const char* entry_dir(EntryKind kind);
// The kind whose directory is `name`, nullopt for any other name.
std::optional<EntryKind> entry_kind_of_dir(std::string_view name);

// One change to a state: set (blob) or remove (nullopt) the entry of `id`.
struct StateEdit {
  EntryKind kind;
  Uuid id;
  std::optional<Oid> blob;
};

struct InitOptions {
  Format format;
  // The vocabulary file's bytes, stored in the root state; format.vocabulary is set from them.
  std::string vocabulary;
  std::string agent;  // stored as xmap.agent when non-empty
};

// A pack of new objects in progress. Objects become visible only after flush(), all at once,
// in one fsynced pack: either every object of a write lands or none does.
class WriteBatch {
 public:
  virtual ~WriteBatch() = default;
  virtual Oid add_blob(std::string_view data) = 0;
  // A plain tree of blobs (mode 0100644) and trees (040000), e.g. a document's (document.h).
  virtual Oid add_tree(const std::vector<std::tuple<std::string, uint32_t, Oid>>& entries) = 0;
  // The tree of `base` (a state) with the edits applied and `summary` as its summary blob.
  // Rewrites only the touched subtrees. Edits name each id at most once.
  virtual Result<Oid> edit_state(const Oid& base, std::span<const StateEdit> edits,
                                 const Summary& summary) = 0;
  // The merge of states in which both sides only added nodes since `base`, as git merges
  // trees (each side's untouched subtrees reused), with `summary`; nullopt when that does not
  // hold or both sides added under one name. Γ∪'s fast path (merge.h).
  virtual Result<std::optional<Oid>> add_only_merge(const Oid& base, const Oid& ours, const Oid& theirs,
                                                     const Summary& summary) = 0;
  // Signed when the repository has a commit signer (Repository::set_commit_signer); fails only
  // when signing does.
  virtual Result<Oid> add_commit(const Oid& tree, std::span<const Oid> parents, const Signature& author,
                                 const Signature& committer, std::string_view message) = 0;
  // Writes the pack and its index, fsyncs both and the directory, makes them visible.
  virtual Status flush() = 0;
};

// A raw change between two states, from a walk that skips equal subtrees: O(change), not
// O(map) (libgit2's tree diff visits every entry).
struct RawChange {
  EntryKind kind;
  Uuid id;
  std::optional<Oid> old_blob, new_blob;
};

// Signs a commit as git's gpg.format=ssh does: gets the commit object without its signature,
// returns the armored signature, which goes in the object's gpgsig header.
using CommitSigner = std::function<Result<std::string>(std::string_view payload)>;

// A commit's signature and the bytes it signs (the object without its gpgsig header).
struct CommitSignature {
  std::string signature, signed_data;
};

class Repository {
 public:
  // Creates a bare xmap repository at `path` with the canonical root commit. Refuses an
  // existing git repository (Code::conflict).
  static Result<Repository> init(const std::string& path, const InitOptions& options);
  // Opens the repository at or above `path` (as git discovers). Code::not_repository when there
  // is none or it holds no xmap state.
  // With `git_environment`, libgit2 honours GIT_DIR, GIT_OBJECT_DIRECTORY and
  // GIT_ALTERNATE_OBJECT_DIRECTORIES, as it must inside a git hook that runs while pushed
  // objects are still in git's quarantine; the caller decides (the library reads no environment).
  static Result<Repository> open(const std::string& path, bool git_environment = false);

  Repository(Repository&&) noexcept;
  Repository& operator=(Repository&&) noexcept;
  ~Repository();

  const Format& format() const;
  // The bytes of the fleet's place vocabulary (Code::not_found when the format names none).
  Result<std::string> vocabulary() const;
  // The git directory (the repository itself when bare).
  std::string git_dir() const;

  // A revision in git's syntax (HEAD~1, ids, ref names) to a commit. Code::not_found otherwise.
  Result<Oid> resolve(std::string_view rev) const;
  // The commit of the branch this repository writes to: HEAD's, unless use_branch() chose one.
  Result<Oid> head() const;
  // Makes head() and update_head() work on `ref` (e.g. "refs/heads/robot3") instead of HEAD's
  // branch: simulations keep many robots as branches of one object store.
  void use_branch(std::string ref);
  // Whether writes fsync packs and refs (default true). Off only for simulations, whose
  // repositories are scratch.
  void set_durable(bool durable);

  // The best common ancestor of two commits, nullopt when they share none.
  Result<std::optional<Oid>> merge_base(const Oid& a, const Oid& b) const;
  // True when `ancestor` is `commit` or reachable from it.
  Result<bool> is_ancestor(const Oid& ancestor, const Oid& commit) const;
  Result<CommitInfo> read_commit(const Oid& commit) const;
  // Commits reachable from `from`, newest first (git's default order), at most `limit`.
  Result<std::vector<Oid>> history(const Oid& from, size_t limit) const;

  Result<Summary> summary(const Oid& state) const;
  // The blob of a node or tombstone in a state, nullopt when absent.
  Result<std::optional<Oid>> entry(const Oid& state, EntryKind kind, const Uuid& id) const;
  Result<std::string> read_blob(const Oid& blob) const;
  // The size of an object from its header, without reading it.
  Result<size_t> object_size(const Oid& id) const;
  Result<Node> read_node(const Oid& blob) const;
  Result<Tombstone> read_tombstone(const Oid& blob) const;
  Result<MatchList> read_matches(const Oid& blob) const;
  Result<PathMemory> read_memory(const Oid& blob) const;

  // Calls `visit` for every node (or tombstone) blob of a state, in path order. Corruption when
  // the tree holds an entry a state may not hold.
  Status for_each(const Oid& state, EntryKind kind,
                  const std::function<Status(const Uuid&, const Oid&)>& visit) const;
  Status diff_states(const Oid& a, const Oid& b, std::vector<RawChange>& out) const;

  // The entries of any tree object as stored, whatever their modes (for fsck).
  struct TreeItem {
    std::string name;
    uint32_t mode;
    Oid id;
  };
  Result<std::vector<TreeItem>> list_tree(const Oid& tree) const;

  // Every commit this object writes from now on is signed by `signer` (empty: unsigned).
  void set_commit_signer(CommitSigner signer);
  // The gpgsig of a commit, nullopt when it is unsigned.
  Result<std::optional<CommitSignature>> commit_signature(const Oid& commit) const;
  // The commits reachable from `tip` and not from `hide`, newest first.
  Result<std::vector<Oid>> commits_between(const Oid& tip, const std::optional<Oid>& hide) const;

  // Takes this repository's writer lock (WriterLock) for as long as this object lives, waiting
  // up to `timeout` for another process to release it. Lock files left by a writer that was
  // killed are removed; their paths are appended to `removed`.
  Status lock_writers(std::chrono::milliseconds timeout, std::vector<std::string>* removed = nullptr);

  std::unique_ptr<WriteBatch> begin_write();
  // Moves the current branch from `expected` to `target` by compare-and-swap: Code::
  // not_fast_forward when another writer moved it first, Code::locked when its lock is held.
  Status update_head(const Oid& expected, const Oid& target, std::string_view reflog_message);

  // Moves any ref (e.g. "refs/xmap/products/...") from `expected` to `target` by compare-and-
  // swap; with `expected` nullopt the ref must not exist yet. Code::not_fast_forward when another
  // writer got there first, Code::locked when its lock is held. Fsynced when durable.
  Status update_ref(const std::string& ref, const std::optional<Oid>& expected, const Oid& target,
                    std::string_view reflog_message);
  // The commit `ref` points at, nullopt when there is no such ref.
  Result<std::optional<Oid>> read_ref(const std::string& ref) const;
  // Every direct ref whose name starts with `prefix` ("refs/xmap/products/"), sorted by name.
  Result<std::vector<std::pair<std::string, Oid>>> list_refs(const std::string& prefix) const;

  // Points `ref` at `target` unconditionally (creating it): for tests and simulations.
  Status update_ref_for_test(const std::string& ref, const Oid& target);

  // Repository configuration (git config), empty when unset.
  std::string config_string(const std::string& key) const;
  // Sets `key` in the repository's own configuration file (git config --local).
  Status set_config(const std::string& key, const std::string& value);

  struct Impl;

 private:
  explicit Repository(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Whether `name` can be a fan-out directory: two lowercase hex digits.
bool is_fanout_name(std::string_view name);

// The path of an entry below the root, e.g. "nodes/1f/a0/<uuid>" for fan-out 2.
std::string entry_path(const Format& format, EntryKind kind, const Uuid& id);

}  // namespace xmap
