#include "xmap/merge/simulate.h"

#include <cmath>
#include <filesystem>

#include <Eigen/Geometry>

#include "xmap/model/codec.h"

namespace xmap {
namespace {

// Box–Muller on the raw generator: the same numbers from one seed with every standard library
// (std::normal_distribution's algorithm is the implementation's choice).
double normal(std::mt19937_64& rng, double mu, double sigma) {
  auto uniform = [&] { return (double(rng() >> 11) + 0.5) / 9007199254740992.0; };
  double u1 = uniform(), u2 = uniform();
  return mu + sigma * std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
}

double per_robot(const std::vector<double>& v, size_t r) { return v.size() == 1 ? v[0] : v[r]; }

// Under Γ_M the toy nodes must be able to match: each is a view of one of a fixed set of toy
// places (random binary descriptors with 3D points), seen from a random pose, with bit noise,
// over a random window of the place's features, so views overlap partly and matching is not
// transitive. Under Γ∪ nodes are bare ids, as in the paper.
struct ToyPlace {
  std::vector<uint8_t> descriptors;  // 32 bytes a feature
  std::vector<Eigen::Vector3f> points;
};
constexpr size_t kToyPlaces = 48, kToyFeatures = 96, kToyView = 64;

std::vector<ToyPlace> make_toy_places(std::mt19937_64& rng) {
  std::vector<ToyPlace> places(kToyPlaces);
  for (ToyPlace& p : places) {
    p.descriptors.resize(kToyFeatures * 32);
    for (auto& b : p.descriptors) b = static_cast<uint8_t>(rng());
    for (size_t i = 0; i < kToyFeatures; ++i) {
      auto u = [&](double lo, double hi) { return float(lo + (hi - lo) * double(rng() >> 11) / 9007199254740992.0); };
      p.points.emplace_back(u(-10, 10), u(-3, 3), u(2, 30));
    }
  }
  return places;
}

void make_toy_view(std::mt19937_64& rng, const ToyPlace& place, Node& n) {
  n.descriptors.kind = "orb";
  n.descriptors.size = 32;
  size_t offset = rng() % (kToyFeatures - kToyView + 1);
  double yaw = (double(rng() % 1000) / 1000.0 - 0.5) * 0.6;
  Eigen::Quaternionf q(Eigen::AngleAxisf(float(yaw), Eigen::Vector3f::UnitY()));
  Eigen::Vector3f t(float(rng() % 400) / 100.f - 2.f, 0.f, float(rng() % 400) / 100.f - 2.f);
  for (size_t k = 0; k < kToyView; ++k) {
    size_t i = offset + k;
    const uint8_t* d = place.descriptors.data() + i * 32;
    size_t at = n.descriptors.data.size();
    n.descriptors.data.insert(n.descriptors.data.end(), d, d + 32);
    for (int f = 0; f < 6; ++f) {
      unsigned b = unsigned(rng() % 256);
      n.descriptors.data[at + b / 8] ^= static_cast<uint8_t>(1u << (b % 8));
    }
    Eigen::Vector3f pv = q.conjugate() * (place.points[i] - t);
    n.keypoints.emplace_back(500.f * pv.x() / pv.z() + 320.f, 500.f * pv.y() / pv.z() + 240.f);
    n.landmarks.push_back({uint32_t(k), pv});
  }
  n.quality["vo_inliers"] = double(rng() % 200);
}

std::string branch(size_t r) { return "refs/heads/robot" + std::to_string(r); }

Result<Oid> tree_of(Repository& repo, size_t r) {
  repo.use_branch(branch(r));
  XMAP_ASSIGN(Oid head, repo.head());
  XMAP_ASSIGN(CommitInfo c, repo.read_commit(head));
  return c.tree;
}

}  // namespace

Result<ConvergenceReport> simulate_convergence(const ConvergenceOptions& o) {
  if (o.robots < 2) return Error(Code::invalid, "need at least 2 robots, not {}", o.robots);
  if (o.forays < 1 || o.trials < 1) return Error(Code::invalid, "need at least one foray and one trial");
  for (const auto* v : {&o.mu, &o.sigma})
    if (v->size() != 1 && v->size() != o.robots)
      return Error(Code::invalid, "give one value of mu and sigma, or one per robot ({})", o.robots);
  for (size_t r = 0; r < o.robots; ++r)
    if (per_robot(o.mu, r) < 0 || per_robot(o.sigma, r) < 0)
      return Error(Code::invalid, "mu and sigma must not be negative");

  ConvergenceReport report;
  report.trials = o.trials;
  std::vector<std::vector<double>> counts(o.forays);  // per basin, per trial
  double sum_mu = 0, sum_var = 0;
  for (size_t r = 0; r < o.robots; ++r) {
    sum_mu += per_robot(o.mu, r);
    sum_var += per_robot(o.sigma, r) * per_robot(o.sigma, r);
  }
  std::mt19937_64 rng(o.seed);
  std::vector<ToyPlace> places;
  if (o.policy == MergePolicy::match) places = make_toy_places(rng);
  for (size_t t = 0; t < o.trials; ++t) {
    std::string dir = (std::filesystem::path(o.scratch) / ("trial" + std::to_string(t))).string();
    XMAP_ASSIGN(Repository repo, Repository::init(dir, {}));
    repo.set_durable(false);
    XMAP_ASSIGN(Oid root, repo.head());
    for (size_t r = 0; r < o.robots; ++r) XMAP_TRY(repo.update_ref_for_test(branch(r), root));
    bool converged = true;
    for (size_t k = 0; k < o.forays; ++k) {
      for (size_t r = 0; r < o.robots; ++r) {
        long n = std::lround(normal(rng, per_robot(o.mu, r), per_robot(o.sigma, r)));
        if (n <= 0) continue;
        PatchInput patch;
        for (long i = 0; i < n; ++i) {
          Node node;
          node.id = Uuid::random(rng);
          node.agent = "robot" + std::to_string(r);
          if (!places.empty()) make_toy_view(rng, places[rng() % places.size()], node);
          XMAP_TRY(canonicalize(node));
          patch.inserts.push_back({std::move(node), size_t(i + 1)});
        }
        PatchOptions po;
        po.agent = "robot" + std::to_string(r);
        po.time = int64_t(k);
        repo.use_branch(branch(r));
        XMAP_TRY(record_patch(repo, patch, "simulation", po).status());
      }
      // Wholesale trade: every robot merges every other, in a fixed order of pairs.
      for (size_t a = 0; a < o.robots; ++a)
        for (size_t b = 0; b < o.robots; ++b) {
          if (a == b) continue;
          repo.use_branch(branch(b));
          XMAP_ASSIGN(Oid theirs, repo.head());
          MergeOptions mo;
          mo.policy = o.policy;
          mo.commit.agent = "robot" + std::to_string(a);
          mo.commit.time = int64_t(k);
          repo.use_branch(branch(a));
          XMAP_TRY(merge_into_head(repo, theirs, mo).status());
        }
      XMAP_ASSIGN(Oid first, tree_of(repo, 0));
      for (size_t r = 1; r < o.robots; ++r) {
        XMAP_ASSIGN(Oid other, tree_of(repo, r));
        if (other != first) {
          if (converged && report.first_failure.empty())
            report.first_failure = fmt::format("trial {} basin {}: robot 0 at {}, robot {} at {}", t, k + 1,
                                               first.short_hex(), r, other.short_hex());
          converged = false;
        }
      }
      XMAP_ASSIGN(Summary s, repo.summary(first));
      counts[k].push_back(double(s.nodes));
    }
    if (converged) ++report.converged;
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
  for (size_t k = 0; k < o.forays; ++k) {
    Basin b;
    b.k = k + 1;
    for (double c : counts[k]) b.mean += c;
    b.mean /= double(counts[k].size());
    for (double c : counts[k]) b.variance += (c - b.mean) * (c - b.mean);
    b.variance = counts[k].size() > 1 ? b.variance / double(counts[k].size() - 1) : 0;
    b.predicted_mean = double(b.k) * sum_mu;
    b.predicted_variance = double(b.k) * sum_var;
    report.basins.push_back(b);
  }
  return report;
}

}  // namespace xmap
