// git-merge-xmap: the merge strategy that `git merge -s xmap` and `git pull -s xmap` run in a
// work-tree clone of an xmap repository. git calls it as
//
//   git-merge-xmap [--XOPT...] BASE... -- HEAD REMOTE
//
// from the top of the work tree (git's try_merge_command: -X options first as "--XOPT", then
// the merge bases, "--", the head as git names it, usually "HEAD", and the remote commit ids).
// It computes the state `xmap merge REMOTE` would give, puts it into git's index and work tree
// with the real git (read-tree), and exits 0; git then writes the index as the tree of its
// merge commit. Any merge it cannot make exits 2 with the index and work tree as they were,
// never 1: 1 means "conflicts left in the index for the user to resolve", and an xmap conflict
// cannot be resolved by editing files; a `git commit` after an exit 1 would record a merge
// that drops the other side's nodes.
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "vision.h"
#include "xmap/merge/merge.h"
#include "xmap/storage/repository.h"

extern char** environ;

// Declares `decl` from a Result, or reports its Status and returns "not handled".
#define XMAP_ASSIGN_OR_FAIL(decl, expr) XMAP_AOF_IMPL(XMAP_CONCAT(xmap_aof_, __LINE__), decl, expr)
#define XMAP_AOF_IMPL(tmp, decl, expr)        \
  auto tmp = (expr);                          \
  if (!tmp.ok()) return fail(tmp.status());   \
  decl = std::move(tmp).value()

namespace xmap::cli {
Result<MergePolicy> parse_policy(const std::string& s);  // cmd_merge.cpp
}  // namespace xmap::cli

namespace {

using namespace xmap;

constexpr int kMerged = 0;
constexpr int kNotHandled = 2;  // git: "the strategy does not handle this merge"

constexpr const char* kUsage =
    "usage: git-merge-xmap [--policy=union|match] BASE... -- HEAD REMOTE\n"
    "\n"
    "The xmap merge strategy for git: run by `git merge -s xmap` and `git pull -s xmap`\n"
    "(or by any merge once `git config pull.twohead xmap` is set), not by hand.\n"
    "-X policy=NAME (git merge -X) chooses the policy; else XMAP_MERGE_POLICY, else the\n"
    "config xmap.policy, else match. Exit 0 merged (the result is in the index and the work\n"
    "tree), 2 not merged (nothing changed).\n";

struct Args {
  std::vector<std::string> xopts;  // as git passes them, "--NAME[=VALUE]"
  std::vector<std::string> bases;
  std::string head;
  std::vector<std::string> remotes;
};

int fail(const std::string& message) {
  std::cerr << "git-merge-xmap: " << message << "\n";
  return kNotHandled;
}

int fail(const Status& status) { return fail(status.message()); }

Result<Args> parse_args(int argc, char** argv) {
  Args a;
  bool separator = false;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (!separator && arg == "--") {
      separator = true;
    } else if (!separator && arg.rfind("--", 0) == 0) {
      a.xopts.push_back(arg);
    } else if (!separator) {
      a.bases.push_back(arg);
    } else if (a.head.empty()) {
      a.head = arg;
    } else {
      a.remotes.push_back(arg);
    }
  }
  if (!separator || a.head.empty())
    return Error(Code::invalid, "usage: git-merge-xmap [--policy=union|match] BASE... -- HEAD REMOTE");
  return a;
}

// Runs git with `args` in the current directory and environment (git's own, which names the
// repository). Its standard output goes to `out` when given, else to our standard error, so
// that nothing but our summary lands on git merge's standard output. Returns git's exit
// status, or -1 when it could not be run or died by a signal.
int run_git(const std::vector<std::string>& args, std::string* out = nullptr) {
  std::vector<std::string> words = {"git"};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  int fds[2] = {-1, -1};
  if (out && ::pipe(fds) != 0) return -1;
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (out) {
    posix_spawn_file_actions_adddup2(&actions, fds[1], 1);
    posix_spawn_file_actions_addclose(&actions, fds[0]);
    posix_spawn_file_actions_addclose(&actions, fds[1]);
  } else {
    posix_spawn_file_actions_adddup2(&actions, 2, 1);
  }
  pid_t pid = 0;
  int rc = ::posix_spawnp(&pid, "git", &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (out) {
    ::close(fds[1]);
    char buf[4096];
    ssize_t n = 0;
    while (rc == 0 && ((n = ::read(fds[0], buf, sizeof buf)) > 0 || (n < 0 && errno == EINTR)))
      if (n > 0) out->append(buf, static_cast<size_t>(n));
    ::close(fds[0]);
  }
  if (rc != 0) return -1;
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// -X policy=NAME, else XMAP_MERGE_POLICY, else xmap.policy, else match (as xmap pull).
Result<MergePolicy> choose_policy(const std::vector<std::string>& xopts) {
  std::string name;
  for (const std::string& x : xopts) {
    if (x.rfind("--policy=", 0) == 0) {
      name = x.substr(9);
      continue;
    }
    return Error(Code::invalid, "unknown strategy option '-X {}' (only -X policy=union|match)", x.substr(2));
  }
  if (name.empty())
    if (const char* env = std::getenv("XMAP_MERGE_POLICY"); env && *env) name = env;
  // Asked of git rather than read with libgit2, so that `git -c xmap.policy=...` (which
  // reaches us only as GIT_CONFIG_PARAMETERS) counts too.
  if (name.empty() && run_git({"config", "--get", "xmap.policy"}, &name) == 0)
    while (!name.empty() && (name.back() == '\n' || name.back() == '\r')) name.pop_back();
  if (name.empty()) name = "match";
  return cli::parse_policy(name);
}

Status check_same_format(const Repository& repo, const Oid& a, const Oid& b) {
  XMAP_ASSIGN(auto ra, repo.list_tree(a));
  XMAP_ASSIGN(auto rb, repo.list_tree(b));
  auto format_of = [](const std::vector<Repository::TreeItem>& items) -> std::optional<Oid> {
    for (const auto& i : items)
      if (i.name == "format") return i.id;
    return std::nullopt;
  };
  if (format_of(ra) != format_of(rb)) return Error(Code::invalid, "the two maps have different formats");
  return Status::Ok();
}

// The state `xmap merge` would leave on the branch, decided the way merge_into_head decides
// it (the same merge base, from libgit2, so the same tree by construction): ours when theirs
// is in our history, theirs when ours is in theirs (xmap would fast-forward; git does too,
// unless --no-ff), else the merged state, whose new objects are flushed into a pack here.
Result<MergeOutcome> merged_state(Repository& repo, const Oid& ours, const Oid& theirs,
                                  const MergeOptions& options) {
  XMAP_ASSIGN(CommitInfo our_commit, repo.read_commit(ours));
  XMAP_ASSIGN(CommitInfo their_commit, repo.read_commit(theirs));
  MergeOutcome out;
  XMAP_ASSIGN(bool up_to_date, repo.is_ancestor(theirs, ours));
  if (up_to_date) {
    out.tree = our_commit.tree;
    return out;
  }
  XMAP_ASSIGN(auto base, repo.merge_base(ours, theirs));
  if (!base)
    return Error(Code::invalid, "{} shares no history with this map (was it made with another format?)",
                 options.theirs_name);
  XMAP_TRY(check_same_format(repo, our_commit.tree, their_commit.tree));
  if (*base == ours) {
    out.tree = their_commit.tree;
    return out;
  }
  XMAP_ASSIGN(CommitInfo base_commit, repo.read_commit(*base));
  auto batch = repo.begin_write();
  XMAP_ASSIGN(out, merge_states(repo, *batch, base_commit.tree, our_commit.tree, their_commit.tree, options));
  XMAP_TRY(batch->flush());
  return out;
}

int run(int argc, char** argv) {
  if (argc == 2 && (std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help")) {
    std::cout << kUsage;
    return kMerged;
  }
  XMAP_ASSIGN_OR_FAIL(Args args, parse_args(argc, argv));
  if (args.remotes.size() != 1)
    return fail(fmt::format("cannot merge {} heads at once; merge one branch at a time", args.remotes.size()));
  const std::string& remote = args.remotes[0];
  std::string theirs_name = remote;
  if (const char* name = std::getenv(("GITHEAD_" + remote).c_str()); name && *name) theirs_name = name;
  // git passes no base for --allow-unrelated-histories; xmap refuses such a merge.
  if (args.bases.empty())
    return fail(fmt::format("{} shares no history with this map (was it made with another format?)", theirs_name));

  // From git's environment: GIT_DIR and friends when set (git --git-dir, worktrees), else
  // discovered from the current directory, the top of the work tree.
  XMAP_ASSIGN_OR_FAIL(Repository repo, Repository::open(".", true));
  MergeOptions options;
  XMAP_ASSIGN_OR_FAIL(options.policy, choose_policy(args.xopts));
  options.theirs_name = theirs_name;
  XMAP_ASSIGN_OR_FAIL(std::unique_ptr<xmap::Matcher> matcher, xmap::cli::repo_matcher(repo));
  options.matcher = matcher.get();
  XMAP_ASSIGN_OR_FAIL(Oid ours, repo.resolve(args.head));
  XMAP_ASSIGN_OR_FAIL(Oid theirs, repo.resolve(remote));

  // git merge leaves it to the strategy to see that the index matches HEAD: a staged change
  // would be carried into the merge commit, whose tree would then not be the merged state.
  int rc = run_git({"diff-index", "--quiet", "--cached", ours.hex(), "--"});
  if (rc == 1) {
    std::cerr << "git-merge-xmap: your index does not match HEAD; commit or unstage these first:\n";
    run_git({"diff-index", "--cached", "--name-only", ours.hex(), "--"});
    return kNotHandled;
  }
  if (rc != 0) return fail("git diff-index failed; is git on PATH?");

  XMAP_ASSIGN_OR_FAIL(MergeOutcome outcome, merged_state(repo, ours, theirs, options));

  // A two-tree read-tree is what checkout does: the index and the work tree go from HEAD's
  // state to the merged one, and it refuses, changing nothing, when that would overwrite a
  // local change or an untracked file. The refresh keeps merely stat-dirty files from
  // counting as changed.
  run_git({"update-index", "-q", "--refresh"});
  if (run_git({"read-tree", "-m", "-u", ours.hex(), outcome.tree.hex()}) != 0)
    return fail("git read-tree could not update the index and work tree; nothing was changed");
  std::cout << fmt::format("xmap {}: state {}: {} inserted, {} deleted\n", merge_policy_name(options.policy),
                           outcome.tree.short_hex(), outcome.stats.inserted, outcome.stats.deleted);
  return kMerged;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    return fail(e.what());
  }
}
