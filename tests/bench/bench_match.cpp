// bench_match: Γ_M (`merge_into_head` with MergePolicy::match) of two robots' divergent patches
// of N nodes each, at several N, against an all-pairs verify_pair baseline timed in the same run
// on a sample and extrapolated to N x N.
//
// Targets: the 2000 x 2000 merge under 5 s, and merge time growing no faster than N log N: at
// each step from N1 to N2, t(N2) / t(N1) <= (N2 log N2) / (N1 log N1) (2.2 for a doubling at
// these sizes; a quadratic matcher gives 4).
//
// Robot A views places P_0..P_{N-1}; robot B views P_0..P_{N/2-1} again (the pairs Γ_M should
// find) and N - N/2 places of its own (which nothing should match). Each side is one
// record_patch onto the shared root commit, A on main and B on refs/heads/b, in one
// repository; each timed merge runs on a fresh copy of it (made and opened untimed), so the
// merge reads its nodes from the object store as `xmap merge` does.
#include <sys/resource.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include <fmt/format.h>

#include "bench_util.h"
#include "places.h"
#include "xmap/merge/merge.h"
#include "xmap/storage/patch.h"

namespace {

constexpr std::string_view kUsage =
    "usage: bench_match [N...] [--sample=K] [--reps=N] [--keep]\n"
    "  N           nodes on each side, one merge per size (default 1000 2000 4000 8000)\n"
    "  --sample=K  all-pairs baseline: verify_pair on K x K pairs, extrapolated (default 100)\n"
    "  --reps=N    timed merges of each size, each on a fresh copy; median (default 3)\n"
    "  --keep      keep the temporary directory\n"
    "Nodes: 500 ORB descriptors (32 B), keypoints and landmarks each (tests/support/places.h).\n"
    "Targets: merge of 2000 x 2000 < 5 s; t(N2)/t(N1) <= N2 log N2 / (N1 log N1). Exit 0 PASS,\n"
    "1 FAIL, 2 error.\n";

constexpr double kTargetSeconds = 5.0;
constexpr uint64_t kTargetSize = 2000;
constexpr size_t kFeatures = 500;       // descriptors a node
constexpr size_t kPlaceFeatures = 550;  // features a place; B's window starts 50 along
constexpr size_t kOffsetB = 50;

// The descriptor matcher, keeping its stage times (MergeStats has only their sum with loading).
class TimedMatcher final : public xmap::Matcher {
 public:
  std::string name() const override { return inner_->name(); }
  xmap::Result<std::vector<xmap::MatchPair>> match(std::span<const xmap::Node> a, std::span<const xmap::Node> b,
                                                   xmap::MatcherStats* stats) override {
    auto r = inner_->match(a, b, &mine);
    if (stats) {
      stats->candidates += mine.candidates;
      stats->accepted += mine.accepted;
      stats->candidate_seconds += mine.candidate_seconds;
      stats->verify_seconds += mine.verify_seconds;
    }
    return r;
  }
  xmap::MatcherStats mine;

 private:
  std::unique_ptr<xmap::Matcher> inner_ = xmap::make_descriptor_matcher();
};

template <typename T>
T need(xmap::Result<T> r, std::string_view what) {
  if (!r.ok()) throw bench::Error(fmt::format("{}: {}", what, r.status().message()));
  return std::move(r).value();
}

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_maxrss) / 1024.0;  // KiB on Linux
}

// CPU seconds of this process (all threads): beside wall time, because others share the cores.
double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + double(ts.tv_nsec) * 1e-9;
}

std::string loadavg() { return bench::chomp(bench::read_file("/proc/loadavg")); }

// One robot's patch: views in order, each with an odometry edge to the one before.
struct Side {
  xmap::PatchInput patch;
  std::vector<int64_t> place;  // per node: the place it views; < 0 for B's own places
  const xmap::Node& node(size_t i) const { return patch.inserts[i].node; }
};

void add_view(Side& s, std::mt19937_64& rng, const xmap::testing::Place& p, size_t offset, double inliers,
              const std::string& agent, int64_t place) {
  xmap::Node n = xmap::testing::make_view(rng, p, {.features = kFeatures, .offset = offset, .inliers = inliers}, agent);
  if (!s.patch.inserts.empty())
    n.edges.push_back(xmap::Edge{s.patch.inserts.back().node.id, xmap::EdgeKind::odometry, {}, std::nullopt});
  if (!xmap::canonicalize(n).ok()) throw bench::Error("a generated node is not canonical");
  s.patch.inserts.push_back({std::move(n), s.patch.inserts.size() + 1});
  s.place.push_back(place);
}

struct SizeResult {
  uint64_t n = 0;
  double total = 0, cpu = 0, match = 0, candidate = 0, verify = 0;  // medians, seconds
  size_t candidates = 0, matched = 0, superseded = 0, true_pairs = 0, true_found = 0;
};

double nlogn(double n) { return n * std::log(n); }

int run(int argc, char** argv) {
  // --sample is this program's own option; the rest is the benchmarks' common command line.
  uint64_t sample = 100;
  std::vector<char*> rest{argv[0]};
  for (int i = 1; i < argc; ++i) {
    std::string_view s = argv[i];
    if (s.starts_with("--sample=")) {
      std::string v(s.substr(9));
      char* end = nullptr;
      sample = std::strtoull(v.c_str(), &end, 10);
      if (v.empty() || *end || sample < 1) {
        fmt::print(stderr, "error: '{}' is not a positive number\n{}", v, kUsage);
        return bench::kExitError;
      }
    } else {
      rest.push_back(argv[i]);
    }
  }
  bench::Args args = bench::parse_args(int(rest.size()), rest.data(), kUsage, 8);
  std::vector<uint64_t> sizes = args.sizes.empty() ? std::vector<uint64_t>{1000, 2000, 4000, 8000} : args.sizes;
  std::sort(sizes.begin(), sizes.end());
  sizes.erase(std::unique(sizes.begin(), sizes.end()), sizes.end());
  if (sizes.front() < 2) throw bench::Error("sizes must be at least 2 (B shares N/2 places with A)");
  const int reps = args.reps_or(3);
  bench::TempDir tmp(args.keep);
  if (args.keep) fmt::print(stderr, "  keeping {}\n", tmp.path());

  fmt::print("bench_match: Γ_M of two divergent patches of N nodes, {} ORB descriptors + keypoints + landmarks each\n",
             kFeatures);
  fmt::print("  B views N/2 of A's places again (window shifted by {} of {} features) and N - N/2 of its own\n",
             kOffsetB, kPlaceFeatures);
  fmt::print("  load average at start: {}\n", loadavg());

  std::vector<SizeResult> results;
  double per_pair = 0, per_pair_cpu = 0;  // all-pairs baseline, seconds per verify_pair
  uint64_t sample_k = 0;
  size_t sample_accepted = 0, sample_indexed = 0;

  for (uint64_t n : sizes) {
    bench::Clock::time_point t0 = bench::Clock::now();
    const uint64_t shared = n / 2;
    std::mt19937_64 rng(20261213 + n);
    Side a, b;
    std::vector<xmap::testing::Place> places;
    places.reserve(n);
    for (uint64_t i = 0; i < n; ++i) places.push_back(xmap::testing::make_place(rng, kPlaceFeatures));
    for (uint64_t i = 0; i < n; ++i) add_view(a, rng, places[i], 0, 100, "robot-a", int64_t(i));
    for (uint64_t i = 0; i < shared; ++i) add_view(b, rng, places[i], kOffsetB, 110, "robot-b", int64_t(i));
    for (uint64_t i = shared; i < n; ++i) {
      xmap::testing::Place own = xmap::testing::make_place(rng, kPlaceFeatures);
      add_view(b, rng, own, kOffsetB, 110, "robot-b", -1 - int64_t(i));
    }
    places.clear();
    places.shrink_to_fit();
    const double t_gen = bench::since(t0);

    const std::string base_path = tmp / fmt::format("n{}.xmap", n), work_path = tmp / "work.xmap";
    t0 = bench::Clock::now();
    {
      xmap::Repository repo = need(xmap::Repository::init(base_path, {xmap::Format{1, 2, xmap::Choice::inliers, {}, {}}, {}, ""}), "init");
      xmap::Oid root = need(repo.head(), "head");
      if (!repo.update_ref_for_test("refs/heads/b", root).ok()) throw bench::Error("cannot make refs/heads/b");
      need(xmap::record_patch(repo, a.patch, "bench", {.subject = "robot a", .agent = "robot-a"}), "record a");
      repo.use_branch("refs/heads/b");
      need(xmap::record_patch(repo, b.patch, "bench", {.subject = "robot b", .agent = "robot-b"}), "record b");
    }
    fmt::print(stderr, "  n={}: generated in {:.1f} s, recorded both sides in {:.1f} s\n", n, t_gen, bench::since(t0));

    std::map<xmap::Uuid, int64_t> place_a, place_b;
    for (size_t i = 0; i < a.place.size(); ++i) place_a.emplace(a.node(i).id, a.place[i]);
    for (size_t i = 0; i < b.place.size(); ++i) place_b.emplace(b.node(i).id, b.place[i]);

    std::vector<double> totals, cpus, matches, cands, verifies;
    SizeResult res;
    res.n = n;
    res.true_pairs = shared;
    std::set<std::pair<xmap::Uuid, xmap::Uuid>> found;  // (A's, B's) of the last run
    for (int rep = 0; rep < reps; ++rep) {
      std::filesystem::remove_all(work_path);
      std::filesystem::copy(base_path, work_path, std::filesystem::copy_options::recursive);
      xmap::Repository repo = need(xmap::Repository::open(work_path), "open the copy");
      xmap::Oid theirs = need(repo.resolve("refs/heads/b"), "resolve b");
      TimedMatcher matcher;
      xmap::MergeOptions o;
      o.policy = xmap::MergePolicy::match;
      o.commit = {.subject = "", .agent = "robot-a"};
      o.theirs_name = "b";
      o.matcher = &matcher;
      t0 = bench::Clock::now();
      const double c0 = cpu_seconds();
      xmap::MergeResult m = need(xmap::merge_into_head(repo, theirs, o), "merge_into_head");
      const double t = bench::since(t0), cpu = cpu_seconds() - c0;
      if (m.kind != xmap::MergeResult::Kind::merged || m.stats.inserted != n)
        throw bench::Error(fmt::format("the merge inserted {} nodes, not {}", m.stats.inserted, n));
      totals.push_back(t);
      cpus.push_back(cpu);
      matches.push_back(m.stats.match_seconds);
      cands.push_back(matcher.mine.candidate_seconds);
      verifies.push_back(matcher.mine.verify_seconds);
      found.clear();
      size_t true_found = 0;
      for (const xmap::MatchDecision& d : m.matches) {
        auto ia = place_a.find(d.ours), ib = place_b.find(d.theirs);
        if (ia == place_a.end() || ib == place_b.end()) throw bench::Error("a match names a node of neither patch");
        if (ia->second == ib->second) ++true_found;
        found.emplace(d.ours, d.theirs);
      }
      if (rep > 0 && (m.stats.matched != res.matched || m.stats.candidates != res.candidates))
        throw bench::Error("two merges of the same patches matched differently");
      res.candidates = m.stats.candidates;
      res.matched = m.stats.matched;
      res.superseded = m.stats.superseded;
      res.true_found = true_found;
      fmt::print(stderr, "  n={} run {}: {:.3f} s, cpu {:.3f} s (match {:.3f} s), load {}\n", n, rep + 1, t, cpu,
                 m.stats.match_seconds, loadavg());
    }
    std::filesystem::remove_all(work_path);
    res.total = bench::median(totals);
    res.cpu = bench::median(cpus);
    res.match = bench::median(matches);
    res.candidate = bench::median(cands);
    res.verify = bench::median(verifies);
    results.push_back(res);

    // The all-pairs baseline, once, on the first size: A's first K nodes against K of B's, half
    // viewing the same places (the sample holds K/2 true pairs) and half B's own places.
    if (per_pair == 0) {
      const uint64_t k = std::min(sample, n - shared);
      std::vector<size_t> bs;
      for (uint64_t j = 0; j < k / 2; ++j) bs.push_back(j);
      for (uint64_t j = 0; j < k - k / 2; ++j) bs.push_back(shared + j);
      xmap::DescriptorMatcherParams p;
      std::set<std::pair<xmap::Uuid, xmap::Uuid>> accepted;
      t0 = bench::Clock::now();
      const double c0 = cpu_seconds();
      for (uint64_t i = 0; i < k; ++i)
        for (size_t j : bs)
          if (xmap::verify_pair(a.node(i), b.node(j), p)) accepted.emplace(a.node(i).id, b.node(j).id);
      const double t = bench::since(t0);
      per_pair = t / double(k * k);
      per_pair_cpu = (cpu_seconds() - c0) / double(k * k);
      sample_k = k;
      sample_accepted = accepted.size();
      std::set<xmap::Uuid> in_a, in_b;
      for (uint64_t i = 0; i < k; ++i) in_a.insert(a.node(i).id);
      for (size_t j : bs) in_b.insert(b.node(j).id);
      for (const auto& pr : found) {
        if (!in_a.count(pr.first) || !in_b.count(pr.second)) continue;
        ++sample_indexed;
        if (!accepted.count(pr)) throw bench::Error("the merge matched a pair that verify_pair refuses");
      }
      fmt::print(stderr, "  all-pairs baseline: {} x {} verify_pair in {:.3f} s, cpu {:.3f} s\n", k, k, t,
                 per_pair_cpu * double(k * k));
    }
    std::filesystem::remove_all(base_path);
  }

  fmt::print("\nmerge_into_head, policy match (median of {} runs, each on a fresh copy; wall seconds):\n", reps);
  fmt::print("  {:>6} {:>9} {:>9} {:>9} {:>10} {:>9} {:>9} {:>11} {:>8} {:>11} {:>7} {:>9}\n", "N", "merge", "cpu",
             "match", "candidate", "verify", "other", "candidates", "matched", "superseded", "recall", "precision");
  for (const SizeResult& r : results) {
    fmt::print("  {:>6} {:>9.3f} {:>9.3f} {:>9.3f} {:>10.3f} {:>9.3f} {:>9.3f} {:>11} {:>8} {:>11} {:>7.4f} {:>9.4f}\n",
               r.n, r.total, r.cpu, r.match, r.candidate, r.verify, r.total - r.candidate - r.verify, r.candidates,
               r.matched,
               r.superseded, double(r.true_found) / double(r.true_pairs),
               r.matched ? double(r.true_found) / double(r.matched) : 0.0);
  }
  fmt::print("  merge: merge_into_head, wall; cpu: this process's CPU seconds during it; the rest are wall:\n"
             "  match: MergeStats.match_seconds (loading V and U + candidate + verify); candidate, verify: the\n"
             "  matcher's stages; other: merge - candidate - verify; recall: true pairs found / N/2 shared\n"
             "  places; precision: true pairs found / matched\n");
  fmt::print("  peak RSS {:.0f} MB; load average at end: {}\n", peak_rss_mb(), loadavg());

  fmt::print("\nall-pairs baseline: verify_pair on {} x {} pairs of the N={} patches: {:.3f} ms a pair; it accepts {}, "
             "the merge matched {} of them (cpu {:.3f} ms a pair)\n",
             sample_k, sample_k, results.front().n, per_pair * 1e3, sample_accepted, sample_indexed, per_pair_cpu * 1e3);
  fmt::print("  {:>6} {:>22} {:>16} {:>24}\n", "N", "all pairs (extrapol.)", "indexed matcher", "ratio all-pairs/indexed");
  for (const SizeResult& r : results) {
    double brute = per_pair * double(r.n) * double(r.n);
    fmt::print("  {:>6} {:>20.1f} s {:>14.3f} s {:>23.1f}x\n", r.n, brute, r.candidate + r.verify,
               brute / (r.candidate + r.verify));
  }

  fmt::print("\n");
  bool growth = true;
  for (size_t i = 1; i < results.size(); ++i) {
    const SizeResult &lo = results[i - 1], &hi = results[i];
    double want = nlogn(double(hi.n)) / nlogn(double(lo.n));
    double quad = (double(hi.n) / double(lo.n)) * (double(hi.n) / double(lo.n));
    double got = hi.total / lo.total;
    growth = growth && got <= want;
    fmt::print("ratio: t({}) / t({}) = {:.2f} merge, {:.2f} merge cpu, {:.2f} matcher (N log N: {:.2f}, quadratic: {:.2f}){}\n",
               hi.n, lo.n, got, hi.cpu / lo.cpu, (hi.candidate + hi.verify) / (lo.candidate + lo.verify), want, quad,
               got <= want ? "" : "  <- faster than N log N");
  }
  for (const SizeResult& r : results) {
    double brute = per_pair * double(r.n) * double(r.n);
    fmt::print("ratio: all-pairs verify_pair (extrapolated) / indexed matcher at N={}: {:.1f}x\n", r.n,
               brute / (r.candidate + r.verify));
  }
  bool pass = growth;
  auto at = std::find_if(results.begin(), results.end(), [](const SizeResult& r) { return r.n == kTargetSize; });
  if (at != results.end()) {
    bool ok = at->total < kTargetSeconds;
    pass = pass && ok;
    fmt::print("{}: Γ_M of {} x {} nodes in {:.3f} s (target < {:.0f} s)\n", ok ? "PASS" : "FAIL", kTargetSize,
               kTargetSize, at->total, kTargetSeconds);
  } else {
    fmt::print("(no N={}: the {:.0f} s target is not judged)\n", kTargetSize, kTargetSeconds);
  }
  fmt::print("{}: merge time grows {} N log N from N={} to N={} (target: every step <= N log N's ratio)\n",
             growth ? "PASS" : "FAIL", growth ? "no faster than" : "faster than", results.front().n,
             results.back().n);
  return pass ? bench::kExitPass : bench::kExitFail;
}

}  // namespace

int main(int argc, char** argv) { return bench::guarded_main(argc, argv, run); }
