// The map's data model: nodes hold what a camera saw at a place, edges the 6-DoF relative
// pose to another node (Section III of the paper). Plain values; validation is in codec.h.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "xmap/model/uuid.h"

namespace xmap {

enum class EdgeKind : uint8_t { odometry = 0, localisation = 1, merge = 2 };

const char* edge_kind_name(EdgeKind k);
std::optional<EdgeKind> parse_edge_kind(std::string_view name);

// A rigid transform: p_target = rotation * p_source + translation, in metres.
struct Pose {
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();

  bool operator==(const Pose& o) const {
    return translation == o.translation && rotation.coeffs() == o.rotation.coeffs();
  }
};

struct Edge {
  Uuid to;
  EdgeKind kind = EdgeKind::odometry;
  Pose pose;
  std::optional<Eigen::Matrix<double, 6, 6>> covariance;

  bool operator==(const Edge& o) const {
    return to == o.to && kind == o.kind && pose == o.pose && covariance == o.covariance;
  }
};

// Binary feature descriptors, `size` bytes each, stored back to back.
struct Descriptors {
  std::string kind;  // e.g. "orb"; empty when the node has none
  uint32_t size = 0;
  std::vector<uint8_t> data;

  uint32_t count() const { return size ? static_cast<uint32_t>(data.size() / size) : 0; }
  bool operator==(const Descriptors&) const = default;
};

// A 3D landmark seen at one keypoint, in the node's frame.
struct Landmark {
  uint32_t keypoint = 0;
  Eigen::Vector3f position = Eigen::Vector3f::Zero();
  bool operator==(const Landmark&) const = default;
};

struct Node {
  Uuid id;
  std::string agent;
  std::optional<double> time;  // seconds
  std::optional<std::string> product;
  std::map<std::string, double> quality;  // e.g. "vo_inliers"
  Descriptors descriptors;
  std::vector<Eigen::Vector2f> keypoints;  // one per descriptor, or none
  std::vector<Landmark> landmarks;         // strictly increasing keypoint index
  std::vector<Edge> edges;                 // strictly increasing (to, kind) once canonical

  bool operator==(const Node&) const = default;
};

// A node that left the live map. Deleted by a user (its content is gone), or superseded: the
// Γ_M survivor n+ (`by`) of a match and the pose of n- in n+'s frame (p_by = pose * p_id). A
// superseded node's content stays in the state (superseded/), so later merges still compare it
// and the live map re-attaches its edges to n+.
struct Tombstone {
  Uuid id;
  struct Supersession {
    Uuid by;
    Pose pose;
    bool operator==(const Supersession&) const = default;
  };
  std::optional<Supersession> superseded;

  bool operator==(const Tombstone&) const = default;
};

// The localiser's verdict that node `id` and `other` show the same place. A pure function of
// the two nodes, so every robot decides a pair alike.
struct Match {
  Uuid other;
  float score = 0;       // appearance similarity in [0, 1]
  uint32_t inliers = 0;  // geometrically verified correspondences
  Pose pose;             // pose of `other` in the frame of `id`: p_id = pose * p_other
  bool operator==(const Match&) const = default;
};

// Every match of one node, by `other` strictly increasing: a grow-only set that merges by union.
struct MatchList {
  Uuid id;
  std::vector<Match> matches;
  bool operator==(const MatchList&) const = default;
};

// Path memory (Linegar et al.): how often each agent's localiser matched node `id`. Counters
// grow after insertion, so they merge as per-agent grow-only counters (maximum per agent).
struct PathMemory {
  Uuid id;
  std::map<std::string, uint64_t> visits;  // agent -> count, counts > 0
  uint64_t total() const {
    uint64_t t = 0;
    for (const auto& [agent, n] : visits) t += n;
    return t;
  }
  bool operator==(const PathMemory&) const = default;
};

}  // namespace xmap
