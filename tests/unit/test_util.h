// Fixtures shared by the unit tests: synthesised nodes and throwaway repositories.
#pragma once

#include <filesystem>
#include <random>
#include <string>

#include "xmap/model/node.h"

namespace xmap::testing {

inline Node make_node(std::mt19937_64& rng, size_t descriptors = 8, size_t edges = 0) {
  Node n;
  n.id = Uuid::random(rng);
  n.agent = "robot1";
  n.time = 12.5;
  n.product = "BROAD";
  n.quality["vo_inliers"] = 140;
  n.descriptors.kind = "orb";
  n.descriptors.size = 32;
  n.descriptors.data.resize(descriptors * 32);
  for (auto& b : n.descriptors.data) b = static_cast<uint8_t>(rng());
  for (size_t i = 0; i < descriptors; ++i) n.keypoints.emplace_back(float(i) * 1.5f, float(i) + 0.25f);
  if (descriptors) n.landmarks.push_back({0, Eigen::Vector3f(1, 2, 3)});
  for (size_t i = 0; i < edges; ++i) {
    Edge e;
    e.to = Uuid::random(rng);
    e.pose.translation = Eigen::Vector3d(1.0 + double(i), 0, 0);
    n.edges.push_back(e);
  }
  return n;
}

// A fresh directory removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "xmap-unit-XXXXXX").string();
    path_ = ::mkdtemp(tmpl.data());
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace xmap::testing
