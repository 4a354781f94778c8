// bench_state: `xmap state` and `xmap stats` on a large map, against `git ls-tree -r HEAD`.
//
// Targets: `xmap state` under 0.1 s; `xmap stats` (O(1) from the summary blob) at most 2x
// `git ls-tree -r HEAD` with stdout to /dev/null.
#include <algorithm>

#include <fmt/format.h>

#include "bench_util.h"

namespace {

constexpr std::string_view kUsage =
    "usage: bench_state [NODES] [--reps=N] [--chunk=N] [--xmap=PATH] [--keep]\n"
    "  NODES      nodes of the map (default 1000000): 64 bytes of ORB descriptors, no keypoints\n"
    "  --reps=N   timed runs of each command after one warm-up; median (default 5)\n"
    "  --chunk=N  nodes per `xmap record` while building (default 100000)\n"
    "Targets: xmap state < 0.1 s; xmap stats <= 2x git ls-tree -r HEAD.\n"
    "Exit 0 PASS, 1 FAIL, 2 error.\n";

constexpr double kStateTarget = 0.1;  // seconds
constexpr double kStatsTarget = 2.0;  // x git ls-tree -r

int run(int argc, char** argv) {
  bench::Args args = bench::parse_args(argc, argv, kUsage, 1);
  const uint64_t nodes = args.size(0, 1000000);
  const int reps = args.reps_or(5);
  const uint64_t chunk = args.chunk ? args.chunk : bench::kDefaultChunk;
  const std::string xmap = bench::xmap_binary(args);
  bench::TempDir tmp(args.keep);
  bench::isolate_environment(tmp.path());

  fmt::print("bench_state: a map of {} small nodes ({} B of descriptors each)\n", nodes,
             bench::MapBuilder::kDescriptorSize * bench::MapBuilder::kDescriptorCount);
  fmt::print("  xmap: {}\n", xmap);
  std::string repo = tmp / "map";
  bench::Clock::time_point t0 = bench::Clock::now();
  bench::MapBuilder b(xmap, repo, tmp.path(), 1);
  b.init();
  b.add_nodes(nodes, chunk, "map");
  fmt::print(stderr, "  [map] built {} nodes in {:.1f} s\n", nodes, bench::since(t0));

  // Check the answers once.
  std::string state = bench::chomp(bench::run_ok({.argv = bench::xmap_argv(xmap, repo, {"state"}), .capture = true}).out);
  std::string tree =
      bench::chomp(bench::run_ok({.argv = bench::git_argv(repo, {"rev-parse", "HEAD^{tree}"}), .capture = true}).out);
  if (state != tree) throw bench::Error(fmt::format("xmap state {} is not HEAD^{{tree}} {}", state, tree));
  std::string stats = bench::run_ok({.argv = bench::xmap_argv(xmap, repo, {"stats"}), .capture = true}).out;
  if (stats.find(fmt::format("\nnodes {}\n", nodes)) == std::string::npos)
    throw bench::Error(fmt::format("xmap stats does not count {} nodes:\n{}", nodes, stats));
  std::string listing =
      bench::run_ok({.argv = bench::git_argv(repo, {"ls-tree", "-r", "HEAD"}), .capture = true}).out;
  size_t entries = size_t(std::count(listing.begin(), listing.end(), '\n'));
  if (entries != nodes + 2) throw bench::Error(fmt::format("git ls-tree -r listed {} entries, not {}", entries, nodes + 2));
  listing.clear();
  listing.shrink_to_fit();

  double t_state = bench::median(bench::time_runs({.argv = bench::xmap_argv(xmap, repo, {"state"})}, reps));
  double t_stats = bench::median(bench::time_runs({.argv = bench::xmap_argv(xmap, repo, {"stats"})}, reps));
  double t_ls = bench::median(bench::time_runs({.argv = bench::git_argv(repo, {"ls-tree", "-r", "HEAD"})}, reps));

  fmt::print("\nmedian of {} runs after a warm-up (wall seconds, process start included, stdout to /dev/null):\n", reps);
  fmt::print("  {:<22} {:>10}\n", "command", "seconds");
  fmt::print("  {:<22} {:>10.4f}\n", "xmap state", t_state);
  fmt::print("  {:<22} {:>10.4f}\n", "xmap stats", t_stats);
  fmt::print("  {:<22} {:>10.4f}   ({} entries)\n", "git ls-tree -r HEAD", t_ls, entries);

  double ratio = t_stats / t_ls;
  fmt::print("\nratio: xmap state / 0.1 s target = {:.3f}x (target < 1)\n", t_state / kStateTarget);
  fmt::print("ratio: xmap stats / git ls-tree -r = {:.3f}x (target <= {:.0f}x)\n", ratio, kStatsTarget);
  bool pass_state = t_state < kStateTarget, pass_stats = ratio <= kStatsTarget;
  fmt::print("{}: xmap state takes {:.4f} s (target < {} s)\n", pass_state ? "PASS" : "FAIL", t_state, kStateTarget);
  fmt::print("{}: xmap stats takes {:.3f}x git ls-tree -r (target <= {:.0f}x)\n", pass_stats ? "PASS" : "FAIL", ratio,
             kStatsTarget);
  bool pass = pass_state && pass_stats;
  fmt::print("{}: bench_state\n", pass ? "PASS" : "FAIL");
  return pass ? bench::kExitPass : bench::kExitFail;
}

}  // namespace

int main(int argc, char** argv) { return bench::guarded_main(argc, argv, run); }
