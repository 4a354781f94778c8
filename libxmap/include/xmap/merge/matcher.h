// The localiser as Γ_M sees it: which nodes of one set show the same place as nodes of
// another. A verdict must depend only on the two nodes and fixed parameters (a threshold, not
// a top-k among the others), never on thread count or timing; otherwise the result of a merge
// would depend on the order of trades and robots would diverge.
#pragma once

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "xmap/model/node.h"
#include "xmap/status.h"

namespace xmap {

struct MatchPair {
  size_t a = 0, b = 0;   // indexes into the two sets
  float score = 0;       // appearance similarity in [0, 1]
  uint32_t inliers = 0;  // geometrically verified correspondences
  // The pose of the node with the greater id in the frame of the smaller (p_small = pose *
  // p_great), whichever of a and b that is, so that a pair has one verdict bit for bit.
  Pose pose;
};

struct MatcherStats {
  size_t candidates = 0;  // pairs that appearance proposed
  size_t accepted = 0;    // pairs that geometry verified
  double candidate_seconds = 0, verify_seconds = 0;
};

class Matcher {
 public:
  virtual ~Matcher() = default;
  virtual std::string name() const = 0;
  // Every pair (a[i], b[j]) that shows one place, sorted by (a, b).
  virtual Result<std::vector<MatchPair>> match(std::span<const Node> a, std::span<const Node> b,
                                               MatcherStats* stats) = 0;
};

// Parameters of the descriptor matcher; fixed for a fleet (they decide pairs).
struct DescriptorMatcherParams {
  // Appearance: two descriptors collide when one of their aligned 32-bit words is equal
  // (multi-index hashing: descriptors within Hamming distance 7 of 256 bits always collide).
  // A pair of nodes is a candidate at this many collisions.
  uint32_t min_collisions = 8;
  // Descriptor matching between a candidate pair: mutual nearest neighbours within this
  // Hamming distance, passing Lowe's ratio test.
  uint32_t max_distance = 64;
  float ratio = 0.8f;
  // Appearance score = mutual matches / descriptors of the smaller node; accepted above this.
  float min_score = 0.05f;
  // Geometry: RANSAC over landmark correspondences (rigid 3D), or keypoints (2D similarity)
  // when either node has no landmarks; inliers recounted at a fixed error.
  // At most this many iterations; fewer once the best sample so far says an all-inlier sample
  // has been drawn with this confidence (adaptive stopping).
  uint32_t ransac_iterations = 256;
  float ransac_confidence = 0.999f;
  float landmark_error = 0.10f;  // metres
  float keypoint_error = 4.0f;   // pixels
  uint32_t min_inliers = 15;
};

// The matcher shipped with the merge: binary descriptors propose (multi-index hashing),
// geometry disposes. RANSAC is seeded from the two node ids, so a pair is decided alike
// wherever and whenever it is decided.
std::unique_ptr<Matcher> make_descriptor_matcher(DescriptorMatcherParams params = {});

// Decides one pair; what match() does for every candidate. Exposed for tests.
std::optional<MatchPair> verify_pair(const Node& a, const Node& b, const DescriptorMatcherParams& p);

}  // namespace xmap
