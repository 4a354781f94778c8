// bench_merge: `xmap merge --policy union b` (Γ∪) of two divergent histories against `git merge-tree
// --write-tree main b` on the same two commits.
//
// Target: xmap merge no slower than git merge-tree (ratio xmap / git <= 1.0).
//
// A map of BASE small nodes is built in repository A, cloned (`git clone --bare`) to B so that
// both share that history, DIVERGENT new nodes are recorded on each side, and B's main is
// fetched into A as refs/heads/b. Each timed run works on a fresh copy of A (`cp -a`, untimed),
// so that neither command finds the objects of an earlier run.
#include <fmt/format.h>

#include "bench_util.h"

namespace {

constexpr std::string_view kUsage =
    "usage: bench_merge [BASE [DIVERGENT]] [--reps=N] [--chunk=N] [--xmap=PATH] [--keep]\n"
    "  BASE       nodes of the shared history (default 24000)\n"
    "  DIVERGENT  nodes recorded on each side after the split (default 2000)\n"
    "  --reps=N   timed runs of each command after one warm-up; median (default 5)\n"
    "  --chunk=N  nodes per `xmap record` while building (default 100000)\n"
    "Nodes are small: 64 bytes of ORB descriptors, no keypoints.\n"
    "Target: xmap merge <= 1.0x git merge-tree --write-tree. Exit 0 PASS, 1 FAIL, 2 error.\n";

constexpr double kTarget = 1.0;

// git merge-tree exits 1 when the merge has conflicts. Both sides rewrite the `summary` blob
// (the node counts), so git always reports that one content conflict; any other conflict, or
// another exit code, is an error. Returns the tree git wrote (the first line of its output).
std::string check_merge_tree(const bench::RunResult& r, const std::vector<std::string>& argv) {
  if (r.exit_code != 0 && r.exit_code != 1)
    throw bench::Error(fmt::format("'{}' exited with {}", bench::join(argv), r.exit_code));
  // --name-only output: the tree, then one line per conflicted path, a blank line, messages.
  std::string out = r.out;
  size_t eol = out.find('\n');
  std::string tree = out.substr(0, eol);
  if (tree.size() != 40) throw bench::Error(fmt::format("git merge-tree printed no tree:\n{}", out));
  std::string rest = eol == std::string::npos ? "" : out.substr(eol + 1);
  std::string conflicts = rest.substr(0, rest.find("\n\n"));
  if (r.exit_code == 1 && conflicts != "summary")
    throw bench::Error(fmt::format("git merge-tree found conflicts other than 'summary':\n{}", out));
  return tree;
}

int run(int argc, char** argv) {
  bench::Args args = bench::parse_args(argc, argv, kUsage, 2);
  const uint64_t base = args.size(0, 24000), divergent = args.size(1, 2000);
  const int reps = args.reps_or(5);
  const uint64_t chunk = args.chunk ? args.chunk : bench::kDefaultChunk;
  const std::string xmap = bench::xmap_binary(args);
  bench::TempDir tmp(args.keep);
  bench::isolate_environment(tmp.path());

  fmt::print("bench_merge: a shared history of {} small nodes ({} B of descriptors each), then {} new nodes on each side\n",
             base, bench::MapBuilder::kDescriptorSize * bench::MapBuilder::kDescriptorCount, divergent);
  fmt::print("  xmap: {}\n", xmap);
  const std::string a = tmp / "a.xmap", b = tmp / "b.xmap";
  bench::Clock::time_point t0 = bench::Clock::now();
  bench::MapBuilder side_a(xmap, a, tmp.path(), 1);
  side_a.init();
  side_a.add_nodes(base, chunk, "base");
  bench::run_ok({.argv = {"git", "clone", "-q", "--bare", a, b}});
  side_a.add_nodes(divergent, chunk, "a");
  bench::MapBuilder side_b(xmap, b, tmp.path(), 2);  // another seed: other node ids
  side_b.add_nodes(divergent, chunk, "b");
  bench::run_ok({.argv = bench::git_argv(a, {"fetch", "-q", b, "main:refs/heads/b"})});
  fmt::print(stderr, "  built {} + 2 x {} nodes in {:.1f} s\n", base, divergent, bench::since(t0));

  auto rev = [&](const std::string& repo, const std::string& what) {
    return bench::chomp(bench::run_ok({.argv = bench::git_argv(repo, {"rev-parse", what}), .capture = true}).out);
  };
  const std::string ours = rev(a, "main"), theirs = rev(a, "b");
  fmt::print("  ours   {} (main)\n  theirs {} (b)\n  base   {}\n", ours, theirs,
             bench::chomp(bench::run_ok({.argv = bench::git_argv(a, {"merge-base", "main", "b"}), .capture = true}).out));

  // Every run gets its own copy of A as it is now, made untimed just before the run.
  const std::string work = tmp / "work.xmap";
  auto fresh_copy = [&] {
    bench::run_ok({.argv = {"rm", "-rf", work}});
    bench::run_ok({.argv = {"cp", "-a", a, work}});
  };
  const std::vector<std::string> xmap_cmd = bench::xmap_argv(xmap, work, {"merge", "--policy", "union", "b"});
  const std::vector<std::string> git_cmd = bench::git_argv(work, {"merge-tree", "--write-tree", "main", "b"});
  const std::vector<std::string> git_check = bench::git_argv(work, {"merge-tree", "--write-tree", "--name-only", "main", "b"});

  // Check once what both say and that they agree on the merged nodes.
  fresh_copy();
  std::string git_tree = check_merge_tree(bench::run({.argv = git_check, .capture = true}), git_check);
  std::string git_nodes = rev(work, git_tree + ":nodes");
  std::string said = bench::chomp(bench::run_ok({.argv = xmap_cmd, .capture = true}).out);
  if (!said.starts_with("merged ") || !said.ends_with(fmt::format(": {} inserted, 0 deleted", divergent)))
    throw bench::Error(fmt::format("xmap merge said '{}', not 'merged …: {} inserted, 0 deleted'", said, divergent));
  if (rev(work, "main^1") != ours || rev(work, "main^2") != theirs)
    throw bench::Error("xmap merge did not make a merge commit of main and b");
  std::string stats = bench::run_ok({.argv = bench::xmap_argv(xmap, work, {"stats"}), .capture = true}).out;
  const uint64_t want_nodes = base + 2 * divergent;
  if (stats.find(fmt::format("\nnodes {}\n", want_nodes)) == std::string::npos)
    throw bench::Error(fmt::format("xmap stats after the merge does not count {} nodes:\n{}", want_nodes, stats));
  std::string xmap_nodes = rev(work, "main^{tree}:nodes");
  if (xmap_nodes != git_nodes)
    throw bench::Error(fmt::format("the merged nodes/ trees differ: xmap {}, git merge-tree {}", xmap_nodes, git_nodes));
  fmt::print("  checked: xmap merge: '{}'; stats: nodes {}; nodes/ tree {} equal to git merge-tree's\n", said,
             want_nodes, xmap_nodes.substr(0, 12));
  fmt::print("  (git merge-tree exits 1: both sides rewrote 'summary', its one content conflict)\n");

  // One untimed warm-up of each, then the timed runs, alternating, each on a fresh copy.
  auto once = [&](const std::vector<std::string>& cmd, bool is_git) {
    fresh_copy();
    bench::RunResult r = bench::run({.argv = cmd});
    if (is_git) {
      if (r.exit_code != 0 && r.exit_code != 1)
        throw bench::Error(fmt::format("'{}' exited with {}", bench::join(cmd), r.exit_code));
    } else if (r.exit_code != 0) {
      throw bench::Error(fmt::format("'{}' exited with {}", bench::join(cmd), r.exit_code));
    } else if (rev(work, "main^2") != theirs) {
      throw bench::Error("xmap merge did not merge b");
    }
    return r.seconds;
  };
  once(xmap_cmd, false);
  once(git_cmd, true);
  std::vector<double> tx, tg;
  for (int i = 0; i < reps; ++i) {
    tx.push_back(once(xmap_cmd, false));
    tg.push_back(once(git_cmd, true));
  }
  bench::run_ok({.argv = {"rm", "-rf", work}});
  double t_xmap = bench::median(tx), t_git = bench::median(tg);

  fmt::print("\nmedian of {} runs after a warm-up, each on a fresh copy of A (wall seconds, process start included):\n",
             reps);
  fmt::print("  {:<44} {:>10}\n", "command", "seconds");
  fmt::print("  {:<44} {:>10.4f}\n", "xmap merge --policy union b", t_xmap);
  fmt::print("  {:<44} {:>10.4f}\n", "git merge-tree --write-tree main b", t_git);
  auto all = [](const std::vector<double>& v) {
    std::string s;
    for (double x : v) s += fmt::format(" {:.4f}", x);
    return s;
  };
  fmt::print("  runs: xmap{}\n        git {}\n", all(tx), all(tg));

  double ratio = t_xmap / t_git;
  fmt::print("\nratio: xmap merge / git merge-tree = {:.2f}x (target <= {:.1f}x)\n", ratio, kTarget);
  bool pass = ratio <= kTarget;
  fmt::print("{}: xmap merge of {} + 2 x {} nodes takes {:.2f}x git merge-tree --write-tree (target <= {:.1f}x)\n",
             pass ? "PASS" : "FAIL", base, divergent, ratio, kTarget);
  return pass ? bench::kExitPass : bench::kExitFail;
}

}  // namespace

int main(int argc, char** argv) { return bench::guarded_main(argc, argv, run); }
