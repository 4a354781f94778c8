// xmap signers: the fleet's allowed signers, kept in the repository as git's
// gpg.ssh.allowedSignersFile, so that xmap and `git verify-commit` trust the same keys.
#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "signing.h"
#include "xmap/model/codec.h"

namespace xmap::cli {
namespace {

namespace fs = std::filesystem;

struct SignersArgs {
  std::string name, key;
};

struct Signer {
  std::string name, type, key;
};

// The allowed signers file: configured, else $GIT_DIR/allowed_signers.
std::string signers_path(const Repository& repo) {
  std::string f = allowed_signers_file(repo);
  return f.empty() ? repo.git_dir() + "allowed_signers" : f;
}

// The lines xmap writes: NAME namespaces="git" TYPE KEY. Other lines (comments, other options)
// are kept as they are.
std::optional<Signer> parse_line(const std::string& line) {
  std::istringstream in(line);
  Signer s;
  std::string opts;
  if (!(in >> s.name >> opts >> s.type >> s.key) || opts != "namespaces=\"git\"") return std::nullopt;
  return s;
}

Result<std::vector<std::string>> read_lines(const std::string& path) {
  std::vector<std::string> out;
  std::error_code ec;
  if (!fs::exists(path, ec)) return out;
  std::ifstream f(path);
  if (!f) return Error(Code::io, "unable to read '{}'", path);
  for (std::string l; std::getline(f, l);) out.push_back(l);
  return out;
}

// Replaces the file as git replaces its files: a new one beside it, renamed over it.
Status write_lines(const std::string& path, const std::vector<std::string>& lines) {
  std::string tmp = path + ".lock";
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return Error(Code::locked, "unable to create '{}': {}", tmp, std::strerror(errno));
  std::string text;
  for (const std::string& l : lines) text += l + "\n";
  bool ok = true;
  for (size_t done = 0; ok && done < text.size();) {
    ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    ok = n > 0;
    if (ok) done += size_t(n);
  }
  ok = ok && ::fsync(fd) == 0;
  int e = errno;
  ok = ::close(fd) == 0 && ok;
  if (!ok || ::rename(tmp.c_str(), path.c_str()) != 0) {
    e = ok ? errno : e;
    ::unlink(tmp.c_str());
    return Error(Code::io, "unable to write '{}': {}", path, std::strerror(e));
  }
  return Status::Ok();
}

int run_add(Context& ctx, const SignersArgs& a) {
  if (!valid_agent_name(a.name))
    return report(ctx, Error(Code::invalid, "'{}' is not a valid agent name", a.name));
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  std::ifstream kf(a.key);
  std::string type, key;
  if (!kf) return report(ctx, Error(Code::invalid, "unable to read the public key '{}'", a.key));
  kf >> type >> key;
  bool known = type.rfind("ssh-", 0) == 0 || type.rfind("ecdsa-", 0) == 0 || type.rfind("sk-", 0) == 0;
  if (!known || key.empty() || key.find_first_not_of(
                                   "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/=") != std::string::npos)
    return report(ctx, Error(Code::invalid, "'{}' is not an SSH public key (want e.g. ssh-ed25519 AAAA...)", a.key));
  std::string path = signers_path(repo);
  XMAP_ASSIGN_OR_REPORT(std::vector<std::string> lines, read_lines(path));
  for (const std::string& l : lines) {
    auto s = parse_line(l);
    if (s && s->name == a.name && s->key == key)
      return report(ctx, Error(Code::conflict, "{} may sign with that key already", a.name));
  }
  lines.push_back(fmt::format("{} namespaces=\"git\" {} {}", a.name, type, key));
  if (Status s = write_lines(path, lines); !s.ok()) return report(ctx, s);
  if (repo.config_string("gpg.ssh.allowedSignersFile").empty())
    if (Status s = repo.set_config("gpg.ssh.allowedSignersFile", path); !s.ok()) return report(ctx, s);
  return kExitOk;
}

int run_remove(Context& ctx, const SignersArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  std::string path = signers_path(repo);
  XMAP_ASSIGN_OR_REPORT(std::vector<std::string> lines, read_lines(path));
  std::vector<std::string> kept;
  for (const std::string& l : lines) {
    auto s = parse_line(l);
    if (!s || s->name != a.name) kept.push_back(l);
  }
  if (kept.size() == lines.size()) return report(ctx, Error(Code::invalid, "{} is not an allowed signer", a.name));
  return report(ctx, write_lines(path, kept));
}

int run_list(Context& ctx) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(std::vector<std::string> lines, read_lines(signers_path(repo)));
  for (const std::string& l : lines)
    if (auto s = parse_line(l)) *ctx.out << s->name << " " << s->type << " " << s->key << "\n";
  return kExitOk;
}

}  // namespace

void setup_signers(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<SignersArgs>();
  CLI::App* cmd = app.add_subcommand("signers", "The agents whose SSH keys may sign patches");
  cmd->require_subcommand(1);
  CLI::App* add = cmd->add_subcommand("add", "Allow NAME to sign with the public key in KEYFILE");
  add->add_option("NAME", a->name, "The agent (a commit's committer)")->required();
  add->add_option("KEYFILE", a->key, "Its SSH public key (e.g. id_ed25519.pub)")->required();
  add->callback([a, &ctx] { ctx.exit_code = run_add(ctx, *a); });
  CLI::App* remove = cmd->add_subcommand("remove", "Take NAME's keys off the list");
  remove->add_option("NAME", a->name, "The agent")->required();
  remove->callback([a, &ctx] { ctx.exit_code = run_remove(ctx, *a); });
  CLI::App* list = cmd->add_subcommand("list", "List the allowed signers: NAME TYPE KEY");
  list->callback([&ctx] { ctx.exit_code = run_list(ctx); });
}

}  // namespace xmap::cli
