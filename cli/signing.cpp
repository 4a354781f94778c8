#include "signing.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "process.h"

namespace xmap::cli {
namespace {

namespace fs = std::filesystem;

bool config_true(const Repository& repo, const std::string& key) {
  std::string v = repo.config_string(key);
  for (char& c : v) c = char(std::tolower(static_cast<unsigned char>(c)));
  return v == "true" || v == "yes" || v == "on" || v == "1";
}

// A file of its own in TMPDIR, removed when this goes (with the .sig ssh-keygen writes beside).
class TempFile {
 public:
  static Result<TempFile> with(std::string_view data) {
    const char* dir = std::getenv("TMPDIR");
    std::string path = std::string(dir && *dir ? dir : "/tmp") + "/xmap-sign-XXXXXX";
    int fd = ::mkstemp(path.data());
    if (fd < 0) return Error(Code::io, "unable to create a temporary file: {}", std::strerror(errno));
    TempFile t(path);
    for (size_t done = 0; done < data.size();) {
      ssize_t n = ::write(fd, data.data() + done, data.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) {
        int e = errno;
        ::close(fd);
        return Error(Code::io, "unable to write '{}': {}", path, std::strerror(e));
      }
      done += size_t(n);
    }
    if (::close(fd) != 0) return Error(Code::io, "unable to write '{}': {}", path, std::strerror(errno));
    return t;
  }
  TempFile(TempFile&& o) noexcept : path_(std::move(o.path_)) { o.path_.clear(); }
  TempFile& operator=(TempFile&&) = delete;
  ~TempFile() {
    if (path_.empty()) return;
    ::unlink(path_.c_str());
    ::unlink((path_ + ".sig").c_str());
    ::unlink((path_ + ".log").c_str());
  }
  const std::string& path() const { return path_; }

 private:
  explicit TempFile(std::string p) : path_(std::move(p)) {}
  std::string path_;
};

Result<std::string> ssh_keygen(const Repository& repo) {
  std::string program = repo.config_string("gpg.ssh.program");
  if (program.empty()) program = "ssh-keygen";
  if (program.find('/') != std::string::npos) return program;
  auto found = find_program(program);
  if (!found.ok())
    return Error(Code::invalid, "cannot sign or check signatures: '{}' is not on PATH (install openssh-client)", program);
  return *found;
}

std::string read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// A path from git's configuration, with a leading ~/ taken as $HOME, as git does.
std::string expand_home(std::string path) {
  const char* home = std::getenv("HOME");
  if (home && path.rfind("~/", 0) == 0) path = std::string(home) + path.substr(1);
  return path;
}

// The canonical root commit every repository of a format starts from: nobody signs it.
bool is_canonical_root(const CommitInfo& c) {
  return c.parents.empty() && c.committer.email == "xmap@invalid" && c.committer.time == 0;
}

}  // namespace

std::string allowed_signers_file(const Repository& repo) {
  return expand_home(repo.config_string("gpg.ssh.allowedSignersFile"));
}

Status configure_signer(Context& ctx, Repository& repo) {
  (void)ctx;
  if (!config_true(repo, "commit.gpgSign")) return Status::Ok();
  std::string format = repo.config_string("gpg.format");
  if (format != "ssh")
    return Error(Code::invalid, "commit.gpgSign is set, but xmap signs with SSH keys only: set gpg.format=ssh (not '{}')",
                 format.empty() ? "openpgp" : format);
  std::string key = repo.config_string("user.signingKey");
  if (key.empty()) return Error(Code::invalid, "commit.gpgSign is set, but user.signingKey names no key");
  if (key.rfind("key::", 0) == 0)
    return Error(Code::invalid, "user.signingKey: give a key file, not a literal key (key::...)");
  key = expand_home(key);
  std::error_code ec;
  if (!fs::exists(key, ec)) return Error(Code::invalid, "user.signingKey: no key file '{}'", key);
  XMAP_ASSIGN(std::string program, ssh_keygen(repo));
  repo.set_commit_signer([program, key](std::string_view payload) -> Result<std::string> {
    XMAP_ASSIGN(TempFile message, TempFile::with(payload));
    // As git runs it: the payload in a file, the signature written beside it as FILE.sig.
    std::string log = message.path() + ".log";
    XMAP_ASSIGN(Finished f, run({program, "-Y", "sign", "-n", "git", "-f", key, message.path()}, "", {}, log));
    if (f.code != 0)
      return Error(Code::io, "unable to sign with '{}' ({} exited {}):{}", key, program, f.code, tail_of(log));
    std::string sig = read_file(message.path() + ".sig");
    if (sig.rfind("-----BEGIN SSH SIGNATURE-----", 0) != 0)
      return Error(Code::io, "unable to sign with '{}': {} wrote no SSH signature", key, program);
    return sig;
  });
  return Status::Ok();
}

Result<CommitCheck> signature_check(Context& ctx, const Repository& repo) {
  (void)ctx;
  if (!config_true(repo, "xmap.requireSigned")) return CommitCheck();
  std::string allowed = allowed_signers_file(repo);
  if (allowed.empty())
    return Error(Code::invalid, "xmap.requireSigned is set, but gpg.ssh.allowedSignersFile names no allowed signers "
                                "(xmap signers add)");
  std::error_code ec;
  if (!fs::exists(allowed, ec)) return Error(Code::invalid, "gpg.ssh.allowedSignersFile: no file '{}'", allowed);
  XMAP_ASSIGN(std::string program, ssh_keygen(repo));
  // A commit checked once (by the fetch of a pull, say) is not checked again by its merge.
  auto good = std::make_shared<std::set<std::string>>();
  return CommitCheck([program, allowed, good](const Repository& view, const Oid& commit) -> Status {
    if (good->count(commit.hex())) return Status::Ok();
    XMAP_ASSIGN(CommitInfo info, view.read_commit(commit));
    if (is_canonical_root(info)) return Status::Ok();
    XMAP_ASSIGN(auto sig, view.commit_signature(commit));
    if (!sig)
      return Error(Code::invalid, "refusing commit {}: it is unsigned, and this repository takes signed patches only "
                                  "(xmap.requireSigned)", commit.short_hex());
    XMAP_ASSIGN(TempFile payload, TempFile::with(sig->signed_data));
    XMAP_ASSIGN(TempFile signature, TempFile::with(sig->signature));
    std::string log = payload.path() + ".log";
    // The signer must be allowed under the committer's name: a robot signs for itself only.
    XMAP_ASSIGN(Finished f, run({program, "-Y", "verify", "-n", "git", "-f", allowed, "-I", info.committer.name, "-s",
                                 signature.path()},
                                "", {}, log, {}, payload.path()));
    if (f.code != 0)
      return Error(Code::invalid, "refusing commit {}: not signed by an allowed signer of '{}' ({}){}",
                   commit.short_hex(), info.committer.name, allowed, tail_of(log, 2));
    good->insert(commit.hex());
    return Status::Ok();
  });
}

Status add_signature_check(Context& ctx, const Repository& repo, FetchOptions& options) {
  XMAP_ASSIGN(CommitCheck check, signature_check(ctx, repo));
  options.check_commit = std::move(check);
  return Status::Ok();
}

Status check_commits(const Repository& repo, const CommitCheck& check, const Oid& tip, const std::optional<Oid>& ours) {
  if (!check) return Status::Ok();
  XMAP_ASSIGN(std::vector<Oid> commits, repo.commits_between(tip, ours));
  for (const Oid& c : commits) XMAP_TRY(check(repo, c));
  return Status::Ok();
}

}  // namespace xmap::cli
