// bench_diff: `xmap diff HEAD~1 HEAD --stat` after a 100-node patch on a small and a large map.
//
// Target: the diff on the large map (1M nodes) costs at most 2x the diff on the small one (10k):
// a diff costs O(change), not O(map). `git diff-tree -r HEAD~1 HEAD` is timed for reference.
#include <algorithm>

#include <fmt/format.h>

#include "bench_util.h"

namespace {

constexpr std::string_view kUsage =
    "usage: bench_diff [SMALL [LARGE [PATCH]]] [--reps=N] [--chunk=N] [--xmap=PATH] [--keep]\n"
    "  SMALL   nodes of the small map (default 10000)\n"
    "  LARGE   nodes of the large map (default 1000000)\n"
    "  PATCH   nodes of the patch recorded on each (default 100)\n"
    "  --reps=N   timed runs of each command after one warm-up; median (default 5)\n"
    "  --chunk=N  nodes per `xmap record` while building (default 100000)\n"
    "Nodes are small: 64 bytes of ORB descriptors, no keypoints.\n"
    "Target: diff on LARGE <= 2x diff on SMALL. Exit 0 PASS, 1 FAIL, 2 error.\n";

constexpr double kTarget = 2.0;

struct Timing {
  double xmap_diff = 0, git_diff_tree = 0;
};

Timing measure(const std::string& xmap, const std::string& repo, uint64_t patch, int reps) {
  // Check what both commands say once, then time them with stdout to /dev/null.
  std::string stat = bench::chomp(
      bench::run_ok({.argv = bench::xmap_argv(xmap, repo, {"diff", "HEAD~1", "HEAD", "--stat"}), .capture = true}).out);
  std::string want = fmt::format("{} inserted, 0 deleted, 0 superseded", patch);
  if (stat != want) throw bench::Error(fmt::format("xmap diff --stat said '{}', not '{}'", stat, want));
  std::string raw =
      bench::run_ok({.argv = bench::git_argv(repo, {"diff-tree", "-r", "HEAD~1", "HEAD"}), .capture = true}).out;
  size_t lines = size_t(std::count(raw.begin(), raw.end(), '\n'));
  if (lines != patch + 1)  // the new node blobs and the summary
    throw bench::Error(fmt::format("git diff-tree printed {} lines, not {}", lines, patch + 1));

  Timing t;
  t.xmap_diff = bench::median(
      bench::time_runs({.argv = bench::xmap_argv(xmap, repo, {"diff", "HEAD~1", "HEAD", "--stat"})}, reps));
  t.git_diff_tree =
      bench::median(bench::time_runs({.argv = bench::git_argv(repo, {"diff-tree", "-r", "HEAD~1", "HEAD"})}, reps));
  return t;
}

int run(int argc, char** argv) {
  bench::Args args = bench::parse_args(argc, argv, kUsage, 3);
  const uint64_t small = args.size(0, 10000), large = args.size(1, 1000000), patch = args.size(2, 100);
  const int reps = args.reps_or(5);
  const uint64_t chunk = args.chunk ? args.chunk : bench::kDefaultChunk;
  const std::string xmap = bench::xmap_binary(args);
  bench::TempDir tmp(args.keep);
  bench::isolate_environment(tmp.path());

  fmt::print("bench_diff: maps of {} and {} small nodes ({} B of descriptors each), a {}-node patch on each\n",
             small, large, bench::MapBuilder::kDescriptorSize * bench::MapBuilder::kDescriptorCount, patch);
  fmt::print("  xmap: {}\n", xmap);
  struct Map {
    const char* label;
    uint64_t nodes;
    std::string repo;
    double build = 0;
    Timing t;
  };
  Map maps[] = {{"small", small, tmp / "small", 0, {}}, {"large", large, tmp / "large", 0, {}}};
  uint64_t seed = 1;
  for (Map& m : maps) {
    bench::Clock::time_point t0 = bench::Clock::now();
    bench::MapBuilder b(xmap, m.repo, tmp.path(), seed++);
    b.init();
    b.add_nodes(m.nodes, chunk, m.label);
    b.add_nodes(patch, chunk, m.label);
    m.build = bench::since(t0);
    fmt::print(stderr, "  [{}] built {} + {} nodes in {:.1f} s\n", m.label, m.nodes, patch, m.build);
  }
  for (Map& m : maps) m.t = measure(xmap, m.repo, patch, reps);

  fmt::print("\nmedian of {} runs after a warm-up (wall seconds, process start included):\n", reps);
  fmt::print("  {:<6} {:>9}  {:>22}  {:>26}\n", "map", "nodes", "xmap diff --stat (s)", "git diff-tree -r (s)");
  for (const Map& m : maps)
    fmt::print("  {:<6} {:>9}  {:>22.4f}  {:>26.4f}\n", m.label, m.nodes, m.t.xmap_diff, m.t.git_diff_tree);

  double ratio = maps[1].t.xmap_diff / maps[0].t.xmap_diff;
  double git_ratio = maps[1].t.git_diff_tree / maps[0].t.git_diff_tree;
  fmt::print("\nratio: xmap diff large / small = {:.2f}x (target <= {:.0f}x)\n", ratio, kTarget);
  fmt::print("ratio: git diff-tree large / small = {:.2f}x (reference)\n", git_ratio);
  for (const Map& m : maps)
    fmt::print("ratio: xmap diff / git diff-tree on {} = {:.2f}x (reference)\n", m.label,
               m.t.xmap_diff / m.t.git_diff_tree);
  bool pass = ratio <= kTarget;
  fmt::print("{}: xmap diff on {} nodes costs {:.2f}x the diff on {} nodes (target <= {:.0f}x)\n",
             pass ? "PASS" : "FAIL", large, ratio, small, kTarget);
  return pass ? bench::kExitPass : bench::kExitFail;
}

}  // namespace

int main(int argc, char** argv) { return bench::guarded_main(argc, argv, run); }
