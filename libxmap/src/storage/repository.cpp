#include "xmap/storage/repository.h"

#include <algorithm>

#include <sys/stat.h>

#include <filesystem>

#include "git.h"
#include "pack_writer.h"
#include "tree_writer.h"
#include "xmap/model/codec.h"
#include "xmap/storage/writer_lock.h"

namespace xmap {

struct Repository::Impl {
  git::RepoPtr repo;
  Format format;
  std::string git_dir;
  std::string branch;  // empty: HEAD's
  bool durable = true;
  std::optional<WriterLock> writer;
  CommitSigner signer;
};

namespace {

std::string format_signature(const Signature& s) {
  int off = s.offset_minutes;
  char sign = off < 0 ? '-' : '+';
  off = std::abs(off);
  return fmt::format("{} <{}> {} {}{:02}{:02}", s.name, s.email, s.time, sign, off / 60, off % 60);
}

std::string commit_header(const Oid& tree, std::span<const Oid> parents, const Signature& author,
                          const Signature& committer) {
  std::string out = fmt::format("tree {}\n", tree.hex());
  for (const Oid& p : parents) out += fmt::format("parent {}\n", p.hex());
  out += fmt::format("author {}\ncommitter {}\n", format_signature(author), format_signature(committer));
  return out;
}

// The commit as git writes it; with `signer`, signed as git signs: the signature of the object
// without it goes in a gpgsig header after the committer, its lines continued by a space.
Result<std::string> commit_object(const Oid& tree, std::span<const Oid> parents, const Signature& author,
                                  const Signature& committer, std::string_view message,
                                  const CommitSigner& signer = nullptr) {
  std::string header = commit_header(tree, parents, author, committer);
  std::string body = "\n" + std::string(message);
  if (!signer) return header + body;
  XMAP_ASSIGN(std::string sig, signer(header + body));
  while (!sig.empty() && sig.back() == '\n') sig.pop_back();
  if (sig.empty()) return Error(Code::io, "the commit signer returned no signature");
  std::string folded;
  for (char c : sig) {
    folded += c;
    if (c == '\n') folded += ' ';
  }
  return header + "gpgsig " + folded + "\n" + body;
}

class PackBatch final : public WriteBatch {
 public:
  PackBatch(git_repository* repo, const Format& format, std::string pack_dir, bool durable, CommitSigner signer)
      : repo_(repo), format_(format), signer_(std::move(signer)), pack_(std::move(pack_dir), durable, [this](const Oid& id) {
          git_oid g = git::to_git(id);
          // Without the refresh a miss costs a lookup, not a rescan of objects/pack.
          return odb_ && git_odb_exists_ext(odb_.get(), &g, GIT_ODB_LOOKUP_NO_REFRESH) == 1;
        }) {
    git_odb* odb = nullptr;
    if (git_repository_odb(&odb, repo_) == 0) odb_.reset(odb);
  }

  Oid add_blob(std::string_view data) override { return pack_.add(ObjectType::blob, data); }

  Oid add_tree(const std::vector<std::tuple<std::string, uint32_t, Oid>>& entries) override {
    std::vector<TreeEntry> items;
    for (const auto& [name, mode, id] : entries) items.push_back(TreeEntry{name, mode, id});
    return pack_.add(ObjectType::tree, serialize_tree(std::move(items)));
  }

  Result<Oid> edit_state(const Oid& base, std::span<const StateEdit> edits,
                         const Summary& summary) override {
    return edit_state_tree(repo_, pack_, format_, base, edits, summary);
  }

  Result<std::optional<Oid>> add_only_merge(const Oid& base, const Oid& ours, const Oid& theirs,
                                             const Summary& summary) override {
    return add_only_merge_tree(repo_, pack_, format_, base, ours, theirs, summary);
  }

  Result<Oid> add_commit(const Oid& tree, std::span<const Oid> parents, const Signature& author,
                         const Signature& committer, std::string_view message) override {
    XMAP_ASSIGN(std::string object, commit_object(tree, parents, author, committer, message, signer_));
    return pack_.add(ObjectType::commit, object);
  }

  Status flush() override {
    XMAP_TRY(pack_.finish());
    if (odb_) XMAP_GIT(git_odb_refresh(odb_.get()), "unable to refresh the object database");
    return Status::Ok();
  }

  // Objects added but not yet flushed are readable by nobody; edit_state reads only trees
  // that are already in the repository or were written by earlier flushes.
 private:
  git_repository* repo_;
  Format format_;
  CommitSigner signer_;
  git::OdbPtr odb_;
  PackWriter pack_;
};

const Signature kRootSignature{"xmap", "xmap@invalid", 0, 0};

Result<Format> read_format(git_repository* repo, const Oid& tree) {
  XMAP_ASSIGN(auto entries, read_tree(repo, tree));
  for (const auto& e : entries) {
    if (e.name != "format" || e.is_tree()) continue;
    git_blob* raw = nullptr;
    git_oid g = git::to_git(e.id);
    XMAP_GIT(git_blob_lookup(&raw, repo, &g), "unable to read the format file");
    git::BlobPtr blob(raw);
    auto f = Format::parse(std::string_view(static_cast<const char*>(git_blob_rawcontent(raw)),
                                            size_t(git_blob_rawsize(raw))));
    if (!f.ok()) return f.status().with_context(fmt::format("'format' ({}): ", e.id.short_hex()));
    return f;
  }
  return Error(Code::corruption, "state {} has no format file", tree.hex());
}

}  // namespace

Repository::Repository(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Repository::Repository(Repository&&) noexcept = default;
Repository& Repository::operator=(Repository&&) noexcept = default;
Repository::~Repository() = default;

const Format& Repository::format() const { return impl_->format; }
std::string Repository::git_dir() const { return impl_->git_dir; }

Result<std::string> Repository::vocabulary() const {
  if (!impl_->format.vocabulary) return Error(Code::not_found, "the repository's format names no vocabulary");
  return read_blob(*impl_->format.vocabulary);
}

Result<Repository> Repository::init(const std::string& path, const InitOptions& options) {
  git::ensure_init();
  if (options.format.fanout < 0 || options.format.fanout > 3)
    return Error(Code::invalid, "fan-out {} out of range 0..3", options.format.fanout);
  if (!options.agent.empty() && !valid_agent_name(options.agent))
    return Error(Code::invalid, "bad agent name '{}'", options.agent);
  XMAP_ASSIGN(git::RepoPtr created, git::create_bare(path));
  git_repository* raw = created.get();
  auto impl = std::make_unique<Impl>();
  impl->repo = std::move(created);
  impl->format = options.format;
  impl->git_dir = git_repository_path(raw);
  Repository repo(std::move(impl));

  if (!options.agent.empty()) {
    git_config* cfg = nullptr;
    XMAP_GIT(git_repository_config(&cfg, raw), "unable to open the repository config");
    git::ConfigPtr config(cfg);
    XMAP_GIT(git_config_set_string(cfg, "xmap.agent", options.agent.c_str()), "unable to set xmap.agent");
  }

  // The canonical root: the same bytes, so the same commit id, on every robot.
  PackWriter pack(repo.git_dir() + "objects/pack", true, [](const Oid&) { return false; });
  Format format = options.format;
  std::optional<Oid> vocabulary;
  if (!options.vocabulary.empty()) vocabulary = pack.add(ObjectType::blob, options.vocabulary);
  format.vocabulary = vocabulary;
  repo.impl_->format = format;
  std::vector<TreeEntry> root{
      {"format", 0100644, pack.add(ObjectType::blob, format.serialize())},
      {"summary", 0100644, pack.add(ObjectType::blob, Summary{}.serialize())}};
  if (vocabulary) root.push_back({"vocabulary", 0100644, *vocabulary});
  Oid tree = pack.add(ObjectType::tree, serialize_tree(root));
  // Never signed: every repository of a format starts from this same commit.
  Oid commit = pack.add(ObjectType::commit, *commit_object(tree, {}, kRootSignature, kRootSignature, "init\n"));
  XMAP_TRY(pack.finish());
  git_reference* ref = nullptr;
  git_oid g = git::to_git(commit);
  XMAP_GIT(git_reference_create(&ref, raw, "refs/heads/main", &g, 0, "xmap init"), "unable to create refs/heads/main");
  git_reference_free(ref);
  return repo;
}

Result<Repository> Repository::open(const std::string& path, bool git_environment) {
  git::ensure_init();
  git_repository* raw = nullptr;
  int rc = git_environment ? git_repository_open_ext(&raw, nullptr, GIT_REPOSITORY_OPEN_FROM_ENV, nullptr)
                           : git_repository_open_ext(&raw, path.c_str(), 0, nullptr);
  if (rc < 0) return Error(Code::not_repository, "not an xmap repository: '{}'", path);
  auto impl = std::make_unique<Impl>();
  impl->repo.reset(raw);
  impl->git_dir = git_repository_path(raw);
  Repository repo(std::move(impl));
  auto head = repo.head();
  if (!head.ok()) return Error(Code::not_repository, "not an xmap repository: '{}' (no commits)", path);
  auto info = repo.read_commit(*head);
  if (!info.ok()) return info.status();
  auto format = read_format(raw, info->tree);
  if (!format.ok())
    return Error(Code::not_repository, "not an xmap repository: '{}' ({})", path, format.status().message());
  repo.impl_->format = *format;
  return repo;
}

Result<Oid> Repository::resolve(std::string_view rev) const {
  git_object* obj = nullptr;
  std::string spec(rev);
  if (git_revparse_single(&obj, impl_->repo.get(), spec.c_str()) < 0)
    return Error(Code::not_found, "unknown revision '{}'", rev);
  git::ObjectPtr o(obj);
  git_object* peeled = nullptr;
  if (git_object_peel(&peeled, obj, GIT_OBJECT_COMMIT) < 0)
    return Error(Code::not_found, "revision '{}' is not a commit", rev);
  git::ObjectPtr p(peeled);
  return git::from_git(*git_object_id(peeled));
}

Result<Oid> Repository::head() const {
  git_oid g;
  const char* ref = impl_->branch.empty() ? "HEAD" : impl_->branch.c_str();
  int rc = git_reference_name_to_id(&g, impl_->repo.get(), ref);
  if (rc < 0) return git::error(rc, fmt::format("unable to resolve {}", ref));
  return git::from_git(g);
}

void Repository::use_branch(std::string ref) { impl_->branch = std::move(ref); }

void Repository::set_durable(bool durable) {
  impl_->durable = durable;
  git_libgit2_opts(GIT_OPT_ENABLE_FSYNC_GITDIR, durable ? 1 : 0);
}

Result<std::optional<Oid>> Repository::merge_base(const Oid& a, const Oid& b) const {
  git_oid out, ga = git::to_git(a), gb = git::to_git(b);
  int rc = git_merge_base(&out, impl_->repo.get(), &ga, &gb);
  if (rc == GIT_ENOTFOUND) return std::optional<Oid>();
  if (rc < 0) return git::error(rc, "unable to find a merge base");
  return std::optional<Oid>(git::from_git(out));
}

Result<bool> Repository::is_ancestor(const Oid& ancestor, const Oid& commit) const {
  if (ancestor == commit) return true;
  git_oid ga = git::to_git(ancestor), gc = git::to_git(commit);
  int rc = git_graph_descendant_of(impl_->repo.get(), &gc, &ga);
  if (rc < 0) return git::error(rc, "unable to walk history");
  return rc == 1;
}

Result<CommitInfo> Repository::read_commit(const Oid& id) const {
  git_commit* raw = nullptr;
  git_oid g = git::to_git(id);
  XMAP_GIT(git_commit_lookup(&raw, impl_->repo.get(), &g), fmt::format("unable to read commit {}", id.hex()));
  git::CommitPtr c(raw);
  CommitInfo info;
  info.id = id;
  info.tree = git::from_git(*git_commit_tree_id(raw));
  for (unsigned i = 0; i < git_commit_parentcount(raw); ++i)
    info.parents.push_back(git::from_git(*git_commit_parent_id(raw, i)));
  auto sig = [](const git_signature* s) {
    return Signature{s->name, s->email, s->when.time, s->when.offset};
  };
  info.author = sig(git_commit_author(raw));
  info.committer = sig(git_commit_committer(raw));
  info.message = git_commit_message_raw(raw);
  return info;
}

Result<std::vector<Oid>> Repository::history(const Oid& from, size_t limit) const {
  git_revwalk* raw = nullptr;
  XMAP_GIT(git_revwalk_new(&raw, impl_->repo.get()), "unable to walk history");
  git::RevwalkPtr walk(raw);
  // Parents before children whatever the clocks said, newest first among unrelated commits.
  git_revwalk_sorting(raw, GIT_SORT_TOPOLOGICAL | GIT_SORT_TIME);
  git_oid g = git::to_git(from);
  XMAP_GIT(git_revwalk_push(raw, &g), "unable to walk history");
  std::vector<Oid> out;
  while (out.size() < limit && git_revwalk_next(&g, raw) == 0) out.push_back(git::from_git(g));
  return out;
}

Result<std::optional<Oid>> Repository::entry(const Oid& state, EntryKind kind, const Uuid& id) const {
  git_tree* raw = nullptr;
  git_oid g = git::to_git(state);
  XMAP_GIT(git_tree_lookup(&raw, impl_->repo.get(), &g), fmt::format("unable to read state {}", state.hex()));
  git::TreePtr tree(raw);
  git_tree_entry* e = nullptr;
  std::string path = entry_path(impl_->format, kind, id);
  int rc = git_tree_entry_bypath(&e, raw, path.c_str());
  if (rc == GIT_ENOTFOUND) return std::optional<Oid>();
  if (rc < 0) return git::error(rc, fmt::format("unable to read '{}'", path));
  std::optional<Oid> out = git::from_git(*git_tree_entry_id(e));
  bool blob = git_tree_entry_filemode_raw(e) == 0100644;
  git_tree_entry_free(e);
  if (!blob) return Error(Code::corruption, "'{}' in state {} is not a blob", path, state.hex());
  return out;
}

Result<std::string> Repository::read_blob(const Oid& id) const {
  git_blob* raw = nullptr;
  git_oid g = git::to_git(id);
  XMAP_GIT(git_blob_lookup(&raw, impl_->repo.get(), &g), fmt::format("unable to read blob {}", id.hex()));
  git::BlobPtr blob(raw);
  return std::string(static_cast<const char*>(git_blob_rawcontent(raw)), size_t(git_blob_rawsize(raw)));
}

Result<size_t> Repository::object_size(const Oid& id) const {
  git_odb* raw = nullptr;
  XMAP_GIT(git_repository_odb(&raw, impl_->repo.get()), "unable to open the object database");
  git::OdbPtr odb(raw);
  size_t size = 0;
  git_object_t type;
  git_oid g = git::to_git(id);
  XMAP_GIT(git_odb_read_header(&size, &type, raw, &g), fmt::format("unable to read object {}", id.hex()));
  return size;
}

Result<Node> Repository::read_node(const Oid& id) const {
  XMAP_ASSIGN(std::string data, read_blob(id));
  auto n = decode_node(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
  if (!n.ok()) return n.status().with_context(fmt::format("node blob {}: ", id.hex()));
  return n;
}

Result<Tombstone> Repository::read_tombstone(const Oid& id) const {
  XMAP_ASSIGN(std::string data, read_blob(id));
  auto t = decode_tombstone(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
  if (!t.ok()) return t.status().with_context(fmt::format("tombstone blob {}: ", id.hex()));
  return t;
}

Result<MatchList> Repository::read_matches(const Oid& id) const {
  XMAP_ASSIGN(std::string data, read_blob(id));
  auto m = decode_matches(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
  if (!m.ok()) return m.status().with_context(fmt::format("match list blob {}: ", id.hex()));
  return m;
}

Result<PathMemory> Repository::read_memory(const Oid& id) const {
  XMAP_ASSIGN(std::string data, read_blob(id));
  auto m = decode_memory(std::span(reinterpret_cast<const uint8_t*>(data.data()), data.size()));
  if (!m.ok()) return m.status().with_context(fmt::format("path memory blob {}: ", id.hex()));
  return m;
}

Result<Summary> Repository::summary(const Oid& state) const {
  XMAP_ASSIGN(auto entries, read_tree(impl_->repo.get(), state));
  for (const auto& e : entries)
    if (e.name == "summary" && !e.is_tree()) {
      XMAP_ASSIGN(std::string text, read_blob(e.id));
      return Summary::parse(text);
    }
  return Error(Code::corruption, "state {} has no summary", state.hex());
}

Status Repository::for_each(const Oid& state, EntryKind kind,
                            const std::function<Status(const Uuid&, const Oid&)>& visit) const {
  git_repository* repo = impl_->repo.get();
  XMAP_ASSIGN(auto root, read_tree(repo, state));
  const char* dir = entry_dir(kind);
  std::optional<Oid> top;
  for (const auto& e : root)
    if (e.name == dir && e.is_tree()) top = e.id;
  if (!top) return Status::Ok();
  std::function<Status(const Oid&, int, const std::string&)> walk =
      [&](const Oid& tree, int depth, const std::string& where) -> Status {
    XMAP_ASSIGN(auto entries, read_tree(repo, tree));
    for (const auto& e : entries) {
      if (depth > 0) {
        if (!e.is_tree() || !is_fanout_name(e.name))
          return Error(Code::corruption, "unexpected entry '{}{}'", where, e.name);
        XMAP_TRY(walk(e.id, depth - 1, where + e.name + "/"));
        continue;
      }
      auto id = Uuid::parse(e.name);
      if (!id || e.is_tree() || id->to_string() != e.name)
        return Error(Code::corruption, "unexpected entry '{}{}'", where, e.name);
      XMAP_TRY(visit(*id, e.id));
    }
    return Status::Ok();
  };
  return walk(*top, impl_->format.fanout, std::string(dir) + "/");
}

Status Repository::diff_states(const Oid& a, const Oid& b, std::vector<RawChange>& out) const {
  return diff_state_trees(impl_->repo.get(), impl_->format, a, b, out);
}

Result<std::vector<Repository::TreeItem>> Repository::list_tree(const Oid& tree) const {
  git_tree* raw = nullptr;
  git_oid g = git::to_git(tree);
  XMAP_GIT(git_tree_lookup(&raw, impl_->repo.get(), &g), fmt::format("unable to read tree {}", tree.hex()));
  git::TreePtr t(raw);
  std::vector<TreeItem> out;
  for (size_t i = 0, n = git_tree_entrycount(raw); i < n; ++i) {
    const git_tree_entry* e = git_tree_entry_byindex(raw, i);
    out.push_back({git_tree_entry_name(e), static_cast<uint32_t>(git_tree_entry_filemode_raw(e)),
                   git::from_git(*git_tree_entry_id(e))});
  }
  return out;
}

void Repository::set_commit_signer(CommitSigner signer) { impl_->signer = std::move(signer); }

Result<std::optional<CommitSignature>> Repository::commit_signature(const Oid& commit) const {
  git_buf sig = GIT_BUF_INIT_CONST(nullptr, 0), data = GIT_BUF_INIT_CONST(nullptr, 0);
  git_oid g = git::to_git(commit);
  int rc = git_commit_extract_signature(&sig, &data, impl_->repo.get(), &g, nullptr);
  if (rc == GIT_ENOTFOUND) {
    git_error_clear();
    // Also when the commit does not exist: tell the two apart.
    XMAP_TRY(read_commit(commit).status());
    return std::optional<CommitSignature>();
  }
  XMAP_GIT(rc, fmt::format("unable to read the signature of {}", commit.hex()));
  CommitSignature out{std::string(sig.ptr, sig.size), std::string(data.ptr, data.size)};
  git_buf_dispose(&sig);
  git_buf_dispose(&data);
  return std::optional<CommitSignature>(std::move(out));
}

Result<std::vector<Oid>> Repository::commits_between(const Oid& tip, const std::optional<Oid>& hide) const {
  git_revwalk* raw = nullptr;
  XMAP_GIT(git_revwalk_new(&raw, impl_->repo.get()), "unable to walk history");
  std::unique_ptr<git_revwalk, void (*)(git_revwalk*)> walk(raw, git_revwalk_free);
  git_oid t = git::to_git(tip);
  XMAP_GIT(git_revwalk_push(raw, &t), fmt::format("unable to walk from {}", tip.hex()));
  if (hide) {
    git_oid h = git::to_git(*hide);
    XMAP_GIT(git_revwalk_hide(raw, &h), fmt::format("unable to walk from {}", hide->hex()));
  }
  std::vector<Oid> out;
  git_oid next;
  int rc;
  while ((rc = git_revwalk_next(&next, raw)) == 0) out.push_back(git::from_git(next));
  if (rc != GIT_ITEROVER) XMAP_GIT(rc, "unable to walk history");
  return out;
}

Status Repository::lock_writers(std::chrono::milliseconds timeout, std::vector<std::string>* removed) {
  if (impl_->writer) return Status::Ok();
  XMAP_ASSIGN(WriterLock lock, WriterLock::acquire(impl_->git_dir, timeout, removed));
  impl_->writer.emplace(std::move(lock));
  return Status::Ok();
}

std::unique_ptr<WriteBatch> Repository::begin_write() {
  return std::make_unique<PackBatch>(impl_->repo.get(), impl_->format, impl_->git_dir + "objects/pack",
                                     impl_->durable, impl_->signer);
}

Status Repository::update_head(const Oid& expected, const Oid& target, std::string_view reflog_message) {
  git_repository* repo = impl_->repo.get();
  git_reference* head = nullptr;
  XMAP_GIT(git_reference_lookup(&head, repo, "HEAD"), "unable to read HEAD");
  git::RefPtr h(head);
  std::string branch = !impl_->branch.empty()                         ? impl_->branch
                       : git_reference_type(head) == GIT_REFERENCE_SYMBOLIC ? git_reference_symbolic_target(head)
                                                                          : "HEAD";
  git_oid want = git::to_git(target), old = git::to_git(expected);
  git_reference* out = nullptr;
  std::string msg(reflog_message);
  XMAP_TRY(WriterLock::begin_ref_update(impl_->git_dir, ref_lock_files(branch)));
  int rc = git_reference_create_matching(&out, repo, branch.c_str(), &want, 1, &old, msg.c_str());
  WriterLock::end_ref_update(impl_->git_dir);
  if (rc == GIT_EMODIFIED)
    return Error(Code::not_fast_forward, "'{}' moved while this command ran; nothing was changed", branch);
  if (rc == GIT_ELOCKED)
    return Error(Code::locked, "'{}' is locked by another process; nothing was changed", branch);
  XMAP_GIT(rc, fmt::format("unable to update '{}'", branch));
  git_reference_free(out);
  return Status::Ok();
}

Status Repository::update_ref(const std::string& ref, const std::optional<Oid>& expected, const Oid& target,
                              std::string_view reflog_message) {
  git_oid want = git::to_git(target);
  git_reference* out = nullptr;
  std::string msg(reflog_message);
  int rc;
  XMAP_TRY(WriterLock::begin_ref_update(impl_->git_dir, ref_lock_files(ref)));
  if (expected) {
    git_oid old = git::to_git(*expected);
    rc = git_reference_create_matching(&out, impl_->repo.get(), ref.c_str(), &want, 1, &old, msg.c_str());
    if (rc == GIT_ENOTFOUND) rc = GIT_EMODIFIED;  // someone removed it
  } else {
    rc = git_reference_create(&out, impl_->repo.get(), ref.c_str(), &want, 0, msg.c_str());
    if (rc == GIT_EEXISTS) rc = GIT_EMODIFIED;
  }
  WriterLock::end_ref_update(impl_->git_dir);
  if (rc == GIT_EMODIFIED)
    return Error(Code::not_fast_forward, "'{}' moved while this command ran; nothing was changed", ref);
  if (rc == GIT_ELOCKED) return Error(Code::locked, "'{}' is locked by another process; nothing was changed", ref);
  XMAP_GIT(rc, fmt::format("unable to update '{}'", ref));
  git_reference_free(out);
  return Status::Ok();
}

Result<std::optional<Oid>> Repository::read_ref(const std::string& ref) const {
  git_oid g;
  int rc = git_reference_name_to_id(&g, impl_->repo.get(), ref.c_str());
  if (rc == GIT_ENOTFOUND) return std::optional<Oid>();
  XMAP_GIT(rc, fmt::format("unable to read '{}'", ref));
  return std::optional<Oid>(git::from_git(g));
}

Result<std::vector<std::pair<std::string, Oid>>> Repository::list_refs(const std::string& prefix) const {
  git_reference_iterator* it = nullptr;
  std::string glob = prefix + "*";
  XMAP_GIT(git_reference_iterator_glob_new(&it, impl_->repo.get(), glob.c_str()), "unable to list refs");
  std::vector<std::pair<std::string, Oid>> out;
  git_reference* ref = nullptr;
  while (git_reference_next(&ref, it) == 0) {
    git::RefPtr r(ref);
    std::string name = git_reference_name(ref);
    if (const git_oid* t = git_reference_target(ref); t && name.rfind(prefix, 0) == 0)
      out.emplace_back(std::move(name), git::from_git(*t));
  }
  git_reference_iterator_free(it);
  std::sort(out.begin(), out.end());
  return out;
}

Status Repository::update_ref_for_test(const std::string& ref, const Oid& target) {
  git_reference* out = nullptr;
  git_oid g = git::to_git(target);
  XMAP_GIT(git_reference_create(&out, impl_->repo.get(), ref.c_str(), &g, 1, "xmap: set"),
           fmt::format("unable to set '{}'", ref));
  git_reference_free(out);
  return Status::Ok();
}

std::string Repository::config_string(const std::string& key) const {
  git_config* cfg = nullptr;
  if (git_repository_config_snapshot(&cfg, impl_->repo.get()) < 0) return {};
  git::ConfigPtr config(cfg);
  const char* v = nullptr;
  if (git_config_get_string(&v, cfg, key.c_str()) < 0 || !v) return {};
  return v;
}

Status Repository::set_config(const std::string& key, const std::string& value) {
  git_config* raw = nullptr;
  XMAP_GIT(git_repository_config(&raw, impl_->repo.get()), "unable to open the configuration");
  git::ConfigPtr config(raw);
  git_config* local = nullptr;
  XMAP_GIT(git_config_open_level(&local, raw, GIT_CONFIG_LEVEL_LOCAL), "unable to open the configuration");
  git::ConfigPtr l(local);
  XMAP_GIT(git_config_set_string(local, key.c_str(), value.c_str()), fmt::format("unable to set {}", key));
  return Status::Ok();
}

}  // namespace xmap
