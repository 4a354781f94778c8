#include "xmap/merge/matcher.h"

#include <algorithm>
#include <bit>
#include <chrono>
#include <complex>
#include <cstring>
#include <random>
#include <unordered_map>
#include <utility>

#include <Eigen/Geometry>

#include "xmap/model/codec.h"

namespace xmap {
namespace {

using Clock = std::chrono::steady_clock;

uint32_t word_at(const uint8_t* d, size_t w) {
  uint32_t v;
  std::memcpy(&v, d + 4 * w, 4);
  return v;
}

// Words with almost all bits equal say little about a place (flat image regions); a fixed
// rule, so that skipping them keeps every verdict a function of the pair alone.
bool informative(uint32_t w) {
  int ones = std::popcount(w);
  return ones >= 4 && ones <= 28;
}

// The hot loops are built twice, with and without the POPCNT instruction (baseline x86-64 has
// none and GCC then calls a library routine); the loader picks one for the CPU. Not under
// ThreadSanitizer: the loader runs the clones' resolver, instrumented, before the sanitizer's
// runtime is up, and every program then dies at start.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_THREAD__)
#define XMAP_POPCNT_CLONES __attribute__((target_clones("popcnt", "default")))
#else
#define XMAP_POPCNT_CLONES
#endif

inline uint32_t hamming(const uint8_t* a, const uint8_t* b, size_t n) {
  uint32_t d = 0;
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    uint64_t x, y;
    std::memcpy(&x, a + i, 8);
    std::memcpy(&y, b + i, 8);
    d += std::popcount(x ^ y);
  }
  for (; i < n; ++i) d += std::popcount(static_cast<unsigned>(a[i] ^ b[i]));
  return d;
}

bool comparable(const Node& a, const Node& b) {
  return !a.descriptors.kind.empty() && a.descriptors.kind == b.descriptors.kind &&
         a.descriptors.size == b.descriptors.size && a.descriptors.size >= 4;
}

// Mutual nearest neighbours with the ratio test applied from `a`'s side.
XMAP_POPCNT_CLONES std::vector<std::pair<uint32_t, uint32_t>> match_descriptors(const Node& a, const Node& b,
                                                             const DescriptorMatcherParams& p) {
  const size_t sz = a.descriptors.size;
  const uint32_t na = a.descriptors.count(), nb = b.descriptors.count();
  const uint8_t* da = a.descriptors.data.data();
  const uint8_t* db = b.descriptors.data.data();
  std::vector<uint32_t> best_b(nb, UINT32_MAX), best_b_from(nb, UINT32_MAX);
  std::vector<std::pair<uint32_t, uint32_t>> forward(na, {UINT32_MAX, UINT32_MAX});  // (j, dist)
  for (uint32_t i = 0; i < na; ++i) {
    uint32_t d1 = UINT32_MAX, d2 = UINT32_MAX, j1 = UINT32_MAX;
    for (uint32_t j = 0; j < nb; ++j) {
      uint32_t d = hamming(da + i * sz, db + j * sz, sz);
      if (d < d1) { d2 = d1; d1 = d; j1 = j; }
      else if (d < d2) d2 = d;
      if (d < best_b[j] || (d == best_b[j] && i < best_b_from[j])) { best_b[j] = d; best_b_from[j] = i; }
    }
    if (j1 == UINT32_MAX || d1 > p.max_distance) continue;
    if (d2 != UINT32_MAX && static_cast<float>(d1) >= p.ratio * static_cast<float>(d2)) continue;
    forward[i] = {j1, d1};
  }
  std::vector<std::pair<uint32_t, uint32_t>> out;
  for (uint32_t i = 0; i < na; ++i)
    if (forward[i].first != UINT32_MAX && best_b_from[forward[i].first] == i) out.emplace_back(i, forward[i].first);
  return out;
}

uint64_t pair_seed(const Uuid& a, const Uuid& b) {
  uint64_t s = 0x9e3779b97f4a7c15ull;
  for (int i = 0; i < 16; ++i) s = (s ^ a.bytes[size_t(i)]) * 0x100000001b3ull;
  for (int i = 0; i < 16; ++i) s = (s ^ b.bytes[size_t(i)]) * 0x100000001b3ull;
  return s;
}

// RANSAC iterations that draw at least one all-inlier sample of `size` points with
// probability p.ransac_confidence when a fraction `w` of the correspondences are inliers (the
// standard adaptive stopping rule). A function of the pair's own samples, so a pair is still
// decided alike everywhere.
uint32_t ransac_needed(double w, int size, const DescriptorMatcherParams& p) {
  double all = std::pow(w, size);
  if (all >= 1) return 1;
  if (all <= 0) return p.ransac_iterations;
  double k = std::ceil(std::log(1 - double(p.ransac_confidence)) / std::log(1 - all));
  return k >= double(p.ransac_iterations) ? p.ransac_iterations : std::max(1u, uint32_t(k));
}

struct Geometry {
  uint32_t inliers = 0;
  Pose pose;  // b in a's frame
};

// Rigid 3D alignment p_a = R p_b + t by RANSAC over 3-point samples, refitted on the inliers.
std::optional<Geometry> verify_landmarks(const std::vector<Eigen::Vector3d>& pa, const std::vector<Eigen::Vector3d>& pb,
                                         uint64_t seed, const DescriptorMatcherParams& p) {
  const size_t n = pa.size();
  if (n < 3) return std::nullopt;
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  const double tol2 = double(p.landmark_error) * p.landmark_error;
  auto count = [&](const Eigen::Matrix4d& T, std::vector<size_t>* which) {
    uint32_t c = 0;
    for (size_t k = 0; k < n; ++k) {
      Eigen::Vector3d q = T.topLeftCorner<3, 3>() * pb[k] + T.topRightCorner<3, 1>();
      if ((q - pa[k]).squaredNorm() <= tol2) {
        ++c;
        if (which) which->push_back(k);
      }
    }
    return c;
  };
  auto fit = [&](const std::vector<size_t>& idx) -> std::optional<Eigen::Matrix4d> {
    Eigen::Matrix3Xd src(3, idx.size()), dst(3, idx.size());
    for (size_t k = 0; k < idx.size(); ++k) {
      src.col(Eigen::Index(k)) = pb[idx[k]];
      dst.col(Eigen::Index(k)) = pa[idx[k]];
    }
    Eigen::Matrix4d T = Eigen::umeyama(src, dst, false);
    if (!T.allFinite()) return std::nullopt;
    return T;
  };
  Eigen::Matrix4d best;
  uint32_t best_count = 0;
  for (uint32_t it = 0, needed = p.ransac_iterations; it < needed; ++it) {
    size_t i = pick(rng), j = pick(rng), k = pick(rng);
    if (i == j || j == k || i == k) continue;
    auto T = fit({i, j, k});
    if (!T) continue;
    uint32_t c = count(*T, nullptr);
    if (c > best_count) {
      best_count = c;
      best = *T;
      needed = std::min(needed, ransac_needed(double(c) / double(n), 3, p));
    }
  }
  if (best_count < 3) return std::nullopt;
  std::vector<size_t> in;
  count(best, &in);
  auto refit = fit(in);
  if (refit && count(*refit, nullptr) >= best_count) best = *refit;
  Geometry g;
  g.inliers = count(best, nullptr);
  Eigen::Matrix3d R = best.topLeftCorner<3, 3>();
  g.pose.rotation = Eigen::Quaterniond(R).normalized();
  g.pose.translation = best.topRightCorner<3, 1>();
  if (!canonicalize_pose(g.pose).ok()) return std::nullopt;
  return g;
}

// A 2D similarity between keypoints by RANSAC over 2-point samples: verifies that the
// correspondences are geometrically consistent. Without depth the relative pose is not
// observed; the identity stands for it (xmap-merge(1)).
std::optional<Geometry> verify_keypoints(const std::vector<Eigen::Vector2d>& pa, const std::vector<Eigen::Vector2d>& pb,
                                         uint64_t seed, const DescriptorMatcherParams& p) {
  const size_t n = pa.size();
  if (n < 2) return std::nullopt;
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  const double tol2 = double(p.keypoint_error) * p.keypoint_error;
  uint32_t best = 0;
  for (uint32_t it = 0, needed = p.ransac_iterations; it < needed; ++it) {
    size_t i = pick(rng), j = pick(rng);
    if (i == j) continue;
    // Similarity as a complex affine map: a = s * b + t with s, t complex.
    std::complex<double> b0(pb[i].x(), pb[i].y()), b1(pb[j].x(), pb[j].y());
    std::complex<double> a0(pa[i].x(), pa[i].y()), a1(pa[j].x(), pa[j].y());
    if (std::abs(b1 - b0) < 1e-9) continue;
    std::complex<double> s = (a1 - a0) / (b1 - b0), t = a0 - s * b0;
    uint32_t c = 0;
    for (size_t k = 0; k < n; ++k) {
      std::complex<double> q = s * std::complex<double>(pb[k].x(), pb[k].y()) + t;
      if (std::norm(q - std::complex<double>(pa[k].x(), pa[k].y())) <= tol2) ++c;
    }
    if (c > best) {
      best = c;
      needed = std::min(needed, ransac_needed(double(c) / double(n), 2, p));
    }
  }
  Geometry g;
  g.inliers = best;
  return g;
}

// LSD radix sort of the bits from `low` up, 16 at a time, through `tmp`; digits that every
// value shares are skipped.
void radix_sort(std::vector<uint64_t>& v, unsigned low, std::vector<uint64_t>& tmp) {
  tmp.resize(v.size());
  std::vector<size_t> count(size_t(1) << 16);
  for (unsigned shift = low; shift < 64; shift += 16) {
    std::fill(count.begin(), count.end(), 0);
    for (uint64_t x : v) ++count[(x >> shift) & 0xffff];
    if (std::any_of(count.begin(), count.end(), [&](size_t c) { return c == v.size(); })) continue;
    size_t sum = 0;
    for (size_t& c : count) sum += std::exchange(c, sum);
    for (uint64_t x : v) tmp[count[(x >> shift) & 0xffff]++] = x;
    v.swap(tmp);
  }
}

size_t words_of(const Node& n) {
  const Descriptors& d = n.descriptors;
  return d.kind.empty() || d.size < 4 ? 0 : d.size / 4;
}

// The informative words at position `w` of every descriptor of `nodes`, as (word << 32 |
// node index), sorted.
XMAP_POPCNT_CLONES void word_keys(std::span<const Node> nodes, size_t w, std::vector<uint64_t>& keys,
                                  std::vector<uint64_t>& tmp) {
  keys.clear();
  for (size_t j = 0; j < nodes.size(); ++j) {
    if (words_of(nodes[j]) <= w) continue;
    const Descriptors& d = nodes[j].descriptors;
    for (uint32_t k = 0; k < d.count(); ++k) {
      uint32_t v = word_at(d.data.data() + size_t(k) * d.size, w);
      if (informative(v)) keys.push_back(uint64_t(v) << 32 | j);
    }
  }
  radix_sort(keys, 32, tmp);
}

class DescriptorMatcher final : public Matcher {
 public:
  explicit DescriptorMatcher(DescriptorMatcherParams p) : p_(p) {}
  std::string name() const override { return "descriptor-v1"; }

  Result<std::vector<MatchPair>> match(std::span<const Node> a, std::span<const Node> b,
                                       MatcherStats* stats) override {
    auto t0 = Clock::now();
    if (a.size() > UINT32_MAX || b.size() > UINT32_MAX)
      return Error(Code::invalid, "the matcher takes at most 2^32 nodes a side");
    // Multi-index hashing as a sort-merge join, one word position at a time (so that the
    // buffers stay small and are reused): equal words at one position of a descriptor of a[i]
    // and one of b[j] are a collision of (i, j).
    size_t positions = 0;
    for (const Node& n : a) positions = std::max(positions, words_of(n));
    std::vector<uint64_t> ka, kb, tmp;
    std::vector<uint64_t> hits;  // (i << 32 | j), once per collision
    for (size_t w = 0; w < positions; ++w) {
      word_keys(a, w, ka, tmp);
      word_keys(b, w, kb, tmp);
      for (size_t x = 0, y = 0; x < ka.size() && y < kb.size();) {
        uint64_t key_a = ka[x] >> 32, key_b = kb[y] >> 32;
        if (key_a < key_b) { ++x; continue; }
        if (key_b < key_a) { ++y; continue; }
        size_t x_end = x, y_end = y;
        while (x_end < ka.size() && ka[x_end] >> 32 == key_a) ++x_end;
        while (y_end < kb.size() && kb[y_end] >> 32 == key_b) ++y_end;
        for (size_t u = x; u < x_end; ++u)
          for (size_t v = y; v < y_end; ++v) hits.push_back(ka[u] << 32 | (kb[v] & 0xffffffffu));
        x = x_end;
        y = y_end;
      }
    }
    radix_sort(hits, 0, tmp);
    std::vector<std::pair<size_t, size_t>> candidates;
    for (size_t x = 0; x < hits.size();) {
      size_t end = x;
      while (end < hits.size() && hits[end] == hits[x]) ++end;
      size_t i = hits[x] >> 32, j = hits[x] & 0xffffffffu;
      if (end - x >= p_.min_collisions && comparable(a[i], b[j])) candidates.emplace_back(i, j);
      x = end;
    }
    std::sort(candidates.begin(), candidates.end());
    auto t1 = Clock::now();
    std::vector<MatchPair> out;
    for (auto [i, j] : candidates) {
      if (a[i].id == b[j].id) continue;
      if (auto m = verify_pair(a[i], b[j], p_)) {
        m->a = i;
        m->b = j;
        out.push_back(*m);
      }
    }
    auto t2 = Clock::now();
    if (stats) {
      stats->candidates += candidates.size();
      stats->accepted += out.size();
      stats->candidate_seconds += std::chrono::duration<double>(t1 - t0).count();
      stats->verify_seconds += std::chrono::duration<double>(t2 - t1).count();
    }
    return out;
  }

 private:
  DescriptorMatcherParams p_;
};

}  // namespace

std::optional<MatchPair> verify_pair(const Node& a_in, const Node& b_in, const DescriptorMatcherParams& p) {
  if (!comparable(a_in, b_in) || a_in.id == b_in.id) return std::nullopt;
  // Decide with the smaller id first, so that (a, b) and (b, a) get one verdict.
  const bool swapped = b_in.id < a_in.id;
  const Node& a = swapped ? b_in : a_in;
  const Node& b = swapped ? a_in : b_in;
  auto pairs = match_descriptors(a, b, p);
  uint32_t smaller = std::min(a.descriptors.count(), b.descriptors.count());
  float score = smaller ? static_cast<float>(pairs.size()) / static_cast<float>(smaller) : 0.0f;
  if (score < p.min_score) return std::nullopt;
  uint64_t seed = pair_seed(a.id, b.id);

  std::optional<Geometry> g;
  if (!a.landmarks.empty() && !b.landmarks.empty()) {
    std::unordered_map<uint32_t, const Landmark*> la, lb;
    for (const Landmark& l : a.landmarks) la.emplace(l.keypoint, &l);
    for (const Landmark& l : b.landmarks) lb.emplace(l.keypoint, &l);
    std::vector<Eigen::Vector3d> pa, pb;
    for (auto [i, j] : pairs) {
      auto ia = la.find(i), ib = lb.find(j);
      if (ia == la.end() || ib == lb.end()) continue;
      pa.push_back(ia->second->position.cast<double>());
      pb.push_back(ib->second->position.cast<double>());
    }
    g = verify_landmarks(pa, pb, seed, p);
  } else if (!a.keypoints.empty() && !b.keypoints.empty()) {
    std::vector<Eigen::Vector2d> pa, pb;
    for (auto [i, j] : pairs) {
      pa.push_back(a.keypoints[i].cast<double>());
      pb.push_back(b.keypoints[j].cast<double>());
    }
    g = verify_keypoints(pa, pb, seed, p);
  }
  if (!g || g->inliers < p.min_inliers) return std::nullopt;
  MatchPair m;
  m.score = std::min(1.0f, score);
  m.inliers = g->inliers;
  m.pose = g->pose;  // canonical: the greater id in the smaller's frame, whatever the order
  return m;
}

std::unique_ptr<Matcher> make_descriptor_matcher(DescriptorMatcherParams params) {
  return std::make_unique<DescriptorMatcher>(params);
}

}  // namespace xmap
