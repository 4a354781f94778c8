// Synthetic places for Γ_M's tests and benchmarks: what a camera would see of a street, made
// from random binary descriptors with 3D landmarks. A place is a strip of features; a node is
// one robot's view of a window of the strip, from its own pose, with bit noise on the
// descriptors and metric noise on the landmarks. Two views match when their windows overlap
// enough, so matching is not transitive (a~b, b~c, a!~c happens), as on a real street.
#pragma once

#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "xmap/model/codec.h"
#include "xmap/model/node.h"

namespace xmap::testing {

struct Place {
  std::vector<std::array<uint8_t, 32>> descriptors;
  std::vector<Eigen::Vector3d> points;  // in the place's frame
};

inline Place make_place(std::mt19937_64& rng, size_t features) {
  Place p;
  std::uniform_real_distribution<double> x(-10, 10), y(-3, 3), z(2, 30);
  for (size_t i = 0; i < features; ++i) {
    std::array<uint8_t, 32> d;
    for (auto& b : d) b = static_cast<uint8_t>(rng());
    p.descriptors.push_back(d);
    p.points.emplace_back(x(rng), y(rng), z(rng));
  }
  return p;
}

struct ViewOptions {
  size_t features = 500;  // how many of the place's features the view holds
  size_t offset = 0;      // where the window starts on the strip
  int bit_flips = 8;      // per descriptor, of 256
  double noise = 0.01;    // metres, per landmark coordinate
  double inliers = 100;   // the node's recorded VO quality
};

// A view of `place` from a random pose; `truth` receives the view's pose in the place frame.
inline Node make_view(std::mt19937_64& rng, const Place& place, const ViewOptions& o, const std::string& agent,
                      Pose* truth = nullptr) {
  Node n;
  n.id = Uuid::random(rng);
  n.agent = agent;
  n.quality["vo_inliers"] = o.inliers;
  n.descriptors.kind = "orb";
  n.descriptors.size = 32;
  std::normal_distribution<double> noise(0, o.noise);
  std::uniform_real_distribution<double> shift(-2, 2), angle(-0.3, 0.3);
  Eigen::Quaterniond q = Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitY()) *
                         Eigen::AngleAxisd(angle(rng) / 3, Eigen::Vector3d::UnitX());
  Eigen::Vector3d t(shift(rng), shift(rng) / 4, shift(rng));
  // The view's frame: p_place = q * p_view + t, so p_view = q^-1 (p_place - t).
  const size_t count = std::min(o.features, place.descriptors.size() - std::min(o.offset, place.descriptors.size()));
  std::uniform_int_distribution<int> bit(0, 255);
  for (size_t k = 0; k < count; ++k) {
    size_t i = o.offset + k;
    auto d = place.descriptors[i];
    for (int f = 0; f < o.bit_flips; ++f) {
      int b = bit(rng);
      d[size_t(b / 8)] ^= static_cast<uint8_t>(1u << (b % 8));
    }
    n.descriptors.data.insert(n.descriptors.data.end(), d.begin(), d.end());
    Eigen::Vector3d pv = q.conjugate() * (place.points[i] - t);
    Eigen::Vector3d noisy = pv + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    n.keypoints.emplace_back(float(500 * pv.x() / pv.z() + 320), float(500 * pv.y() / pv.z() + 240));
    n.landmarks.push_back({uint32_t(k), noisy.cast<float>()});
  }
  if (truth) {
    truth->rotation = q;
    truth->translation = t;
  }
  (void)canonicalize(n);
  return n;
}

}  // namespace xmap::testing
