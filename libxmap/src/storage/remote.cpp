#include "xmap/storage/remote.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <fmt/ranges.h>

#include "git.h"
#include "xmap/storage/writer_lock.h"

namespace xmap {
namespace {

namespace fs = std::filesystem;

constexpr const char* kIncoming = "refs/xmap/incoming/";

// libgit2's local transport wants an absolute path (or file://): a path given relative to where
// the command ran is made absolute, as git does when it records a clone's origin.
std::string normalise_url(const std::string& url) {
  if (url.find("://") != std::string::npos) return url;
  std::error_code ec;
  if (fs::exists(url, ec)) return fs::absolute(url, ec).lexically_normal().string();
  return url;
}


// ssh credentials come from the ssh agent, as git's do; other transports need none.
int agent_credentials(git_credential** out, const char* /*url*/, const char* username, unsigned int allowed,
                      void* /*payload*/) {
  if (allowed & GIT_CREDENTIAL_SSH_KEY) return git_credential_ssh_key_from_agent(out, username ? username : "git");
  return GIT_PASSTHROUGH;
}

int on_transfer(const git_indexer_progress* stats, void* payload) {
  auto* self = static_cast<std::pair<TransferProgress*, const FetchOptions*>*>(payload);
  TransferProgress& p = *self->first;
  p.total_objects = stats->total_objects;
  p.received_objects = stats->received_objects;
  p.indexed_objects = stats->indexed_objects;
  p.received_bytes = stats->received_bytes;
  if (self->second->progress) self->second->progress(p);
  return 0;
}

Status fsync_dir(const std::string& dir) {
  int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return Error(Code::io, "unable to open '{}': {}", dir, std::strerror(errno));
  int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) return Error(Code::io, "unable to fsync '{}': {}", dir, std::strerror(errno));
  return Status::Ok();
}

Result<git::RepoPtr> open_git(const std::string& git_dir) {
  git::ensure_init();
  git_repository* raw = nullptr;
  XMAP_GIT(git_repository_open_ext(&raw, git_dir.c_str(), GIT_REPOSITORY_OPEN_NO_SEARCH, nullptr),
           fmt::format("unable to open '{}'", git_dir));
  return git::RepoPtr(raw);
}

class GitQuarantine final : public Quarantine {
 public:
  ~GitQuarantine() override {
    tmp_repo_.reset();
    std::error_code ec;
    if (!dir_.empty()) fs::remove_all(dir_, ec);
  }

  Status run(const std::string& repo_git_dir, const std::string& url, const FetchOptions& options) {
    XMAP_ASSIGN(real_, open_git(repo_git_dir));
    real_dir_ = git_repository_path(real_.get());
    // Beside the real object store, on the same filesystem, so accept() is a rename.
    std::string tmpl = real_dir_ + "xmap-incoming-XXXXXX";
    if (!::mkdtemp(tmpl.data())) return Error(Code::io, "unable to create '{}': {}", tmpl, std::strerror(errno));
    dir_ = tmpl;
    git_repository_init_options init = GIT_REPOSITORY_INIT_OPTIONS_INIT;
    init.flags = GIT_REPOSITORY_INIT_BARE;
    git_repository* raw = nullptr;
    XMAP_GIT(git_repository_init_ext(&raw, dir_.c_str(), &init), "unable to create the quarantine");
    tmp_repo_.reset(raw);
    {
      std::ofstream alt(dir_ + "/objects/info/alternates");
      alt << fs::absolute(real_dir_ + "objects").string() << "\n";
      if (!alt) return Error(Code::io, "unable to write the quarantine's alternates");
    }
    // Reopen so the odb sees the alternates; mirror our refs so negotiation sends them as haves.
    tmp_repo_.reset();
    XMAP_ASSIGN(tmp_repo_, open_git(dir_));
    git_reference_iterator* it = nullptr;
    XMAP_GIT(git_reference_iterator_glob_new(&it, real_.get(), "refs/*"), "unable to list refs");
    git_reference* ref = nullptr;
    while (git_reference_next(&ref, it) == 0) {
      git::RefPtr r(ref);
      const git_oid* target = git_reference_target(ref);
      if (!target) continue;
      git_reference* copy = nullptr;
      if (git_reference_create(&copy, tmp_repo_.get(), git_reference_name(ref), target, 1, nullptr) == 0)
        git_reference_free(copy);
    }
    git_reference_iterator_free(it);

    git_remote* remote = nullptr;
    XMAP_GIT(git_remote_create_anonymous(&remote, tmp_repo_.get(), normalise_url(url).c_str()),
             fmt::format("unable to use '{}' as a remote", url));
    std::unique_ptr<git_remote, void (*)(git_remote*)> rp(remote, git_remote_free);
    git_fetch_options fo = GIT_FETCH_OPTIONS_INIT;
    std::pair<TransferProgress*, const FetchOptions*> payload{&stats_, &options};
    fo.callbacks.transfer_progress = on_transfer;
    fo.callbacks.payload = &payload;
    fo.callbacks.credentials = agent_credentials;
    fo.download_tags = GIT_REMOTE_DOWNLOAD_TAGS_NONE;
    fo.update_fetchhead = 0;
    std::vector<std::string> spec_text;
    if (options.refs.empty()) spec_text.push_back(std::string("+refs/heads/*:") + kIncoming + "*");
    for (const std::string& r : options.refs) {
      int valid = 0;
      if (r.rfind("refs/", 0) != 0 || git_reference_name_is_valid(&valid, r.c_str()) != 0 || !valid)
        return Error(Code::invalid, "'{}' is not a ref name", r);
      spec_text.push_back(fmt::format("+{}:{}{}", r, kIncoming, r.substr(5)));
    }
    std::vector<char*> specs;
    for (std::string& t : spec_text) specs.push_back(t.data());
    git_strarray refspecs{specs.data(), specs.size()};
    XMAP_GIT(git_remote_fetch(remote, &refspecs, &fo, nullptr), fmt::format("unable to fetch from '{}'", url));
    {  // the quarantine is a fresh repository: every pack in it came now
      std::error_code ec;
      for (const auto& e : fs::directory_iterator(dir_ + "/objects/pack", ec))
        if (e.path().extension() == ".pack") stats_.pack_bytes += size_t(e.file_size(ec));
    }
    git_buf head = GIT_BUF_INIT;
    if (git_remote_default_branch(&head, remote) == 0 && head.ptr) {
      std::string h = head.ptr;
      if (h.rfind("refs/heads/", 0) == 0) head_ = h.substr(11);
    }
    git_buf_dispose(&head);

    XMAP_GIT(git_reference_iterator_glob_new(&it, tmp_repo_.get(), (std::string(kIncoming) + "*").c_str()),
             "unable to list fetched refs");
    while (git_reference_next(&ref, it) == 0) {
      git::RefPtr r(ref);
      if (const git_oid* t = git_reference_target(ref))
        branches_.emplace_back(std::string(git_reference_name(ref)).substr(std::strlen(kIncoming)), git::from_git(*t));
    }
    git_reference_iterator_free(it);
    if (branches_.empty() && !options.refs.empty())
      return Error(Code::not_found, "'{}' has none of {}", url, fmt::join(options.refs, ", "));
    if (branches_.empty()) return Error(Code::not_found, "'{}' has no branches", url);
    bool has_head = false;
    for (const auto& b : branches_) has_head |= b.first == head_;
    if (!has_head) head_ = branches_.front().first;
    // The view's HEAD is the peer's HEAD branch.
    git_reference* sym = nullptr;
    XMAP_GIT(git_reference_symbolic_create(&sym, tmp_repo_.get(), "HEAD", (kIncoming + head_).c_str(), 1, nullptr),
             "unable to point the quarantine's HEAD");
    git_reference_free(sym);
    return Status::Ok();
  }

  const std::vector<std::pair<std::string, Oid>>& branches() const override { return branches_; }
  const std::string& head_branch() const override { return head_; }
  const TransferProgress& stats() const override { return stats_; }
  Result<Repository> open_view() const override { return Repository::open(dir_); }

  Result<std::vector<Oid>> new_commits() const override {
    git_revwalk* raw = nullptr;
    XMAP_GIT(git_revwalk_new(&raw, tmp_repo_.get()), "unable to walk the fetched history");
    git::RevwalkPtr walk(raw);
    git_revwalk_sorting(raw, GIT_SORT_TOPOLOGICAL | GIT_SORT_REVERSE);
    for (const auto& [name, id] : branches_) {
      git_oid g = git::to_git(id);
      XMAP_GIT(git_revwalk_push(raw, &g), "unable to walk the fetched history");
    }
    // Hide what the real repository already has: those commits were verified when they came.
    git_reference_iterator* it = nullptr;
    XMAP_GIT(git_reference_iterator_glob_new(&it, real_.get(), "refs/*"), "unable to list refs");
    git_reference* ref = nullptr;
    while (git_reference_next(&ref, it) == 0) {
      git::RefPtr r(ref);
      if (const git_oid* t = git_reference_target(ref)) git_revwalk_hide(raw, t);
    }
    git_reference_iterator_free(it);
    std::vector<Oid> out;
    git_oid g;
    while (git_revwalk_next(&g, raw) == 0) out.push_back(git::from_git(g));
    return out;
  }

  bool known(const Oid& id) const override {
    git_odb* odb = nullptr;
    if (git_repository_odb(&odb, real_.get()) != 0) return false;
    git::OdbPtr o(odb);
    git_oid g = git::to_git(id);
    return git_odb_exists(odb, &g) == 1;
  }

  Status accept(const std::string& remote) override {
    std::string from = dir_ + "/objects/pack", to = real_dir_ + "objects/pack";
    std::vector<fs::path> packs;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(from, ec))
      if (e.path().extension() == ".pack") packs.push_back(e.path());
    for (const fs::path& pack : packs) {
      for (const char* ext : {".pack", ".idx"}) {  // the pack lands before its index
        fs::path src = pack;
        src.replace_extension(ext);
        int fd = ::open(src.c_str(), O_RDONLY);
        if (fd >= 0) {
          ::fsync(fd);
          ::close(fd);
        }
        fs::rename(src, fs::path(to) / src.filename(), ec);
        if (ec) return Error(Code::io, "unable to move '{}' into the repository: {}", src.string(), ec.message());
      }
    }
    XMAP_TRY(fsync_dir(to));
    git_odb* odb = nullptr;
    if (git_repository_odb(&odb, real_.get()) == 0) {
      git_odb_refresh(odb);
      git_odb_free(odb);
    }
    std::vector<std::string> locks;
    if (remote.empty()) {
      locks = ref_lock_files("FETCH_HEAD");
    } else {
      for (const auto& [branch, id] : branches_) {
        auto l = ref_lock_files(fmt::format("refs/remotes/{}/{}", remote, branch));
        locks.insert(locks.end(), l.begin(), l.end());
      }
    }
    XMAP_TRY(WriterLock::begin_ref_update(real_dir_, locks));
    struct EndUpdate {
      const std::string& dir;
      ~EndUpdate() { WriterLock::end_ref_update(dir); }
    } end_update{real_dir_};
    if (remote.empty()) {
      // A peer named by path or URL, not a configured remote: as git, only FETCH_HEAD records
      // what came (the peer's HEAD branch).
      for (const auto& [branch, id] : branches_) {
        if (branch != head_) continue;
        git_reference* out = nullptr;
        git_oid g = git::to_git(id);
        XMAP_GIT(git_reference_create(&out, real_.get(), "FETCH_HEAD", &g, 1, "xmap fetch"),
                 "unable to update FETCH_HEAD");
        git_reference_free(out);
      }
      return Status::Ok();
    }
    for (const auto& [branch, id] : branches_) {
      std::string name = fmt::format("refs/remotes/{}/{}", remote, branch);
      git_reference* out = nullptr;
      git_oid g = git::to_git(id);
      XMAP_GIT(git_reference_create(&out, real_.get(), name.c_str(), &g, 1, "xmap fetch"),
               fmt::format("unable to update '{}'", name));
      git_reference_free(out);
    }
    return Status::Ok();
  }

 private:
  git::RepoPtr real_, tmp_repo_;
  std::string real_dir_, dir_;
  std::vector<std::pair<std::string, Oid>> branches_;
  std::string head_ = "main";
  TransferProgress stats_;
};

bool valid_remote_name(std::string_view s) {
  if (s.empty() || s.size() > 64 || s[0] == '-' || s[0] == '.') return false;
  for (char c : s)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_' && c != '.') return false;
  return s.find("..") == std::string_view::npos;
}

}  // namespace

Result<std::unique_ptr<Quarantine>> Quarantine::fetch(const std::string& repo_git_dir, const std::string& url,
                                                      const FetchOptions& options) {
  auto q = std::make_unique<GitQuarantine>();
  XMAP_TRY(q->run(repo_git_dir, url, options));
  return std::unique_ptr<Quarantine>(std::move(q));
}

Status remote_add(const std::string& git_dir, const std::string& name, const std::string& url) {
  if (!valid_remote_name(name)) return Error(Code::invalid, "bad remote name '{}'", name);
  XMAP_ASSIGN(git::RepoPtr repo, open_git(git_dir));
  git_remote* r = nullptr;
  int rc = git_remote_create(&r, repo.get(), name.c_str(), normalise_url(url).c_str());
  if (rc == GIT_EEXISTS) return Error(Code::invalid, "remote '{}' already exists", name);
  XMAP_GIT(rc, fmt::format("unable to add remote '{}'", name));
  git_remote_free(r);
  return Status::Ok();
}

Status remote_remove(const std::string& git_dir, const std::string& name) {
  XMAP_ASSIGN(git::RepoPtr repo, open_git(git_dir));
  int rc = git_remote_delete(repo.get(), name.c_str());
  if (rc == GIT_ENOTFOUND) return Error(Code::invalid, "no such remote '{}'", name);
  XMAP_GIT(rc, fmt::format("unable to remove remote '{}'", name));
  return Status::Ok();
}

Result<std::vector<std::pair<std::string, std::string>>> remote_list(const std::string& git_dir) {
  XMAP_ASSIGN(git::RepoPtr repo, open_git(git_dir));
  git_strarray names{nullptr, 0};
  XMAP_GIT(git_remote_list(&names, repo.get()), "unable to list remotes");
  std::vector<std::pair<std::string, std::string>> out;
  for (size_t i = 0; i < names.count; ++i) {
    git_remote* r = nullptr;
    if (git_remote_lookup(&r, repo.get(), names.strings[i]) == 0) {
      out.emplace_back(names.strings[i], git_remote_url(r) ? git_remote_url(r) : "");
      git_remote_free(r);
    }
  }
  git_strarray_dispose(&names);
  return out;
}

Result<std::string> remote_url(const std::string& git_dir, const std::string& name) {
  XMAP_ASSIGN(git::RepoPtr repo, open_git(git_dir));
  git_remote* r = nullptr;
  if (valid_remote_name(name) && git_remote_lookup(&r, repo.get(), name.c_str()) == 0) {
    std::string url = git_remote_url(r) ? git_remote_url(r) : "";
    git_remote_free(r);
    return url;
  }
  return name;
}

Result<bool> is_remote(const std::string& git_dir, const std::string& name) {
  XMAP_ASSIGN(auto remotes, remote_list(git_dir));
  for (const auto& r : remotes)
    if (r.first == name) return true;
  return false;
}

Status push_branch(const std::string& git_dir, const std::string& url, const std::string& branch,
                   const FetchOptions& options) {
  XMAP_ASSIGN(git::RepoPtr repo, open_git(git_dir));
  git_remote* remote = nullptr;
  XMAP_GIT(git_remote_create_anonymous(&remote, repo.get(), normalise_url(url).c_str()),
           fmt::format("unable to use '{}'", url));
  std::unique_ptr<git_remote, void (*)(git_remote*)> rp(remote, git_remote_free);
  git_push_options po = GIT_PUSH_OPTIONS_INIT;
  struct Payload {
    std::string rejected;
    std::string remote;  // what the peer said on the side band: a hook's reasons
    TransferProgress progress;
    const FetchOptions* options;
  } payload{{}, {}, {}, &options};
  po.callbacks.payload = &payload;
  po.callbacks.credentials = agent_credentials;
  po.callbacks.sideband_progress = [](const char* str, int len, void* data) {
    auto& text = static_cast<Payload*>(data)->remote;
    if (text.size() < 65536) text.append(str, size_t(len));
    return 0;
  };
  po.callbacks.push_update_reference = [](const char* ref, const char* status, void* data) {
    if (status) static_cast<Payload*>(data)->rejected = fmt::format("{}: {}", ref, status);
    return 0;
  };
  po.callbacks.push_transfer_progress = [](unsigned int current, unsigned int total, size_t bytes, void* data) {
    auto* p = static_cast<Payload*>(data);
    p->progress.received_objects = current;
    p->progress.total_objects = total;
    p->progress.received_bytes = bytes;
    if (p->options->progress) p->options->progress(p->progress);
    return 0;
  };
  std::string spec = fmt::format("refs/heads/{0}:refs/heads/{0}", branch);
  char* specs[] = {spec.data()};
  git_strarray refspecs{specs, 1};
  int rc = git_remote_push(remote, &refspecs, &po);
  if (rc == GIT_ENONFASTFORWARD)
    return Error(Code::not_fast_forward, "'{}' has moved on: fetch, merge and push again", url);
  XMAP_GIT(rc, fmt::format("unable to push to '{}'", url));
  if (!payload.rejected.empty()) {
    // The peer's own words, as git shows them: "remote: " before each line.
    std::string said;
    size_t start = 0;
    std::string& t = payload.remote;
    for (size_t i = 0; i <= t.size(); ++i) {
      if (i < t.size() && t[i] != '\n' && t[i] != '\r') continue;
      if (i > start) said += "\nremote: " + t.substr(start, i - start);
      start = i + 1;
    }
    return Error(Code::not_fast_forward, "'{}' refused the push ({}){}", url, payload.rejected, said);
  }
  return Status::Ok();
}

Status set_branch(const std::string& git_dir, const std::string& branch, const Oid& commit) {
  XMAP_ASSIGN(git::RepoPtr repo, open_git(git_dir));
  git_reference* out = nullptr;
  git_oid g = git::to_git(commit);
  std::string name = "refs/heads/" + branch;
  XMAP_GIT(git_reference_create(&out, repo.get(), name.c_str(), &g, 1, "xmap clone"),
           fmt::format("unable to set '{}'", name));
  git_reference_free(out);
  return Status::Ok();
}

Status init_bare(const std::string& path) { return git::create_bare(path).status(); }

}  // namespace xmap
