// The localiser (Section III-A): is the robot at a place its map knows, and where? A frame's
// ORB features become a DBoW2-style tf-idf vector; the inverted index proposes map nodes; the
// direct index restricts descriptor matching to features under one vocabulary node; geometry
// disposes: PnP RANSAC on the node's 3D landmarks when it has them, else the essential matrix
// (or a homography where the scene is planar), inliers recounted at a fixed error and accepted
// above a fixed threshold. The same verification decides Γ_M's pairs (make_localiser_matcher).
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "xmap/merge/matcher.h"
#include "xmap/model/node.h"
#include "xmap/status.h"
#include "xmap/vision/features.h"
#include "xmap/vision/vocabulary.h"

namespace xmap::vision {

// Pinhole intrinsics in pixels. `calibrated` is false for the documented guess made from the
// image size alone (focal 1.2 × the larger side, principal point at the centre, as COLMAP
// guesses), under which geometry counts inliers with the calibration-free fundamental matrix.
struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;
  bool calibrated = false;

  static Intrinsics guess(int width, int height);
  // OpenCV FileStorage (YAML or XML) with `camera_matrix` (3×3) and optionally
  // `image_width`/`image_height`. Code::invalid names what is missing.
  static Result<Intrinsics> load(const std::string& path);
  bool valid() const { return fx > 0 && fy > 0 && std::isfinite(cx) && std::isfinite(cy); }
};

// A node recorded from frames keeps its camera in its quality figures, so that any robot can
// verify against it: camera_fx, camera_fy, camera_cx, camera_cy (pixels).
void set_node_intrinsics(Node& node, const Intrinsics& k);
std::optional<Intrinsics> node_intrinsics(const Node& node);

// Parameters fixed for a fleet (they decide localisations and Γ_M's pairs).
struct LocaliserParams {
  // Candidates: at most this many of the inverted index's best, at least this score.
  uint32_t max_candidates = 4;
  float min_bow_score = 0.015f;
  // The inverted index is walked for the query's heaviest words only (the rarest, shortest
  // posting lists), which keeps a query's cost nearly flat as the map grows; the candidates
  // it finds are then scored exactly. Γ_M's matcher walks every word.
  uint32_t query_words = 120;
  // Direct index: features are matched only under one vocabulary node this many levels above
  // the leaves.
  uint32_t direct_levels_up = 2;
  // Descriptor matching: nearest neighbour within this Hamming distance, Lowe's ratio.
  uint32_t max_distance = 64;
  float ratio = 0.8f;
  // Geometry, inliers recounted at these errors whatever the estimator reported.
  float reprojection_error = 4.0f;  // pixels (PnP, homography)
  float epipolar_error = 1.5f;      // pixels, Sampson distance (essential, fundamental)
  uint32_t ransac_iterations = 500;
  double ransac_confidence = 0.999;
  uint32_t min_inliers = 30;        // accepted at this many and above
  // A metric pose further than this from the node is refused: a node shows its place within a
  // street's few metres, and beyond them PnP on distant facades (and on repeated window grids)
  // gives poses metres off with many inliers. EBN records a new experience there instead.
  float max_offset = 8.0f;          // metres
  // A homography replaces the essential matrix when it explains this share of its inliers.
  float planar_ratio = 0.8f;
  // Γ_M verifies a pair only within the nodes' product neighbourhood (Section VIII-E: the value
  // of data bounds "the local graph neighbourhood that the localiser matches foreign content
  // within"): when both carry street-block labels "NAME/NN" (the catalogue's), the same NAME
  // and blocks at most this many apart. Pairs with any other label, or none, are verified. A
  // pair's verdict still depends on the two nodes alone. Negative: no bound.
  int product_hops = 1;
  // Γ_M's "same place": a pair whose metric pose puts the nodes further apart than this is not
  // one. Of a matched pair one node is superseded, and the one kept must still serve the
  // frames the other did; with pairs up to max_offset apart, merges of robots that drove one
  // street thinned its map to about one robot's node count with gaps between them, and trading
  // lost to EBN (README, case study 3). 2 m is the tolerance of a correct localisation (a pose
  // further off is a false one), so nodes further apart are two places: at 4 m (half of
  // max_offset, the value before) bench_localise's merge superseded nodes whose frames the
  // node kept did not serve under another condition, and admitted a false pair 2.9 m apart.
  // Non-metric poses are not bounded.
  float same_place = 2.0f;  // metres
  // Γ_M's pair also needs this share of its ratio-test matches to be inliers. A look-alike
  // facade down the street (the world's repeated window grids) passes PnP with 30-40 inliers
  // of 80-90 matches, the rest of the view disagreeing; frames of one place agree far more.
  // bench_localise's merge section measured, on ST-ANNES, BEVINGTON, RHODES, BLACKHALL and
  // TRINITY: look-alike pairs 0.40 and 0.43, true pairs 0.54 and above; the value was chosen
  // there and then checked on four other streets (README). A localisation does not use it:
  // EBN's odometry gate refuses its look-alikes, and Γ_M has no odometry between two robots.
  float pair_inlier_ratio = 0.5f;
};

// Whether two products are within `hops` street blocks of each other ("NAME/NN" labels), or
// either is not such a label (so that nothing is ruled out that the labels do not place).
bool within_products(const std::optional<std::string>& a, const std::optional<std::string>& b, int hops);

// What localisation needs of an image: its features, its camera, and where depth or stereo
// gave one, the 3D point of a keypoint in the camera's frame (NaN where none).
struct View {
  Features features;
  Intrinsics camera;
  std::vector<Eigen::Vector3f> points;  // empty, or one per keypoint
  BowVector bow;
  FeatureVector direct;
  bool has_points() const { return !points.empty(); }
};

// A node's view (its descriptors, keypoints, landmarks and camera), quantised.
View node_view(const Node& node, const Vocabulary& vocab, const LocaliserParams& p);
// Quantises a view made from a frame.
void quantise(View& view, const Vocabulary& vocab, const LocaliserParams& p);

enum class Geometry { none, pnp, essential, fundamental, homography, rigid };
const char* geometry_name(Geometry g);

// The verdict of one view against another.
struct Verification {
  uint32_t matches = 0;  // descriptor matches that passed the ratio test
  uint32_t inliers = 0;  // matches consistent with the geometry at the fixed error
  Geometry geometry = Geometry::none;
  // Pose of `query` in the frame of `ref`: p_ref = pose * p_query. Translation is metric with
  // PnP and up to scale (unit length) from the essential matrix or a homography.
  Pose pose;
  bool metric = false;
  // With Geometry::homography: query pixels to ref pixels.
  Eigen::Matrix3d homography = Eigen::Matrix3d::Identity();
};

// Descriptor matching restricted by the direct index, then geometry. Deterministic: OpenCV's
// RANSAC seeds its generator afresh on every call.
Verification verify(const View& query, const View& ref, const LocaliserParams& p);

struct Timing {
  double extract_ms = 0, query_ms = 0, verify_ms = 0;
};

struct Localisation {
  bool ok = false;
  Uuid node;                 // the matched node when ok
  uint32_t inliers = 0;
  float score = 0;           // appearance: the tf-idf score of the matched node
  Pose pose;                 // the frame's pose in the node's frame (p_node = pose * p_frame)
  Geometry geometry = Geometry::none;
  bool metric = false;
  uint32_t candidates = 0;   // nodes verified
  // The best tf-idf score of any node scored (the prior's and the index's), ok or not: the
  // frame's appearance similarity to the map, which EBN keeps as a new node's `appearance`.
  float best_score = 0;
  Timing timing;
};

// An index of map nodes to localise against. add() is O(features); localise() costs in
// proportion to the postings its words touch and the candidates it verifies, not to the map.
class Localiser {
 public:
  Localiser(std::shared_ptr<const Vocabulary> vocab, FeatureParams features, LocaliserParams params);

  void add(const Node& node);
  size_t size() const { return views_.size(); }
  bool contains(const Uuid& id) const { return index_.count(id) != 0; }

  // Localises a view (already quantised). `prior`: the node the robot was last localised at
  // and its graph neighbours, verified first: a robot that knows where it was does not jump to
  // a look-alike place down the street (perceptual aliasing); the index's candidates follow.
  // `accept(node, pose)`, when given, may still refuse a candidate that geometry accepted
  // (EBN's odometry gate); the next candidate is then tried.
  Localisation localise(const View& view, std::span<const Uuid> prior = {},
                        const std::function<bool(const Uuid&, const Pose&)>& accept = {}) const;

  // The nodes joined to `id` by an edge either way, among those added (by id).
  std::vector<Uuid> neighbours(const Uuid& id) const;
  // The pose of `to` in the frame of `from` composed along the fewest edges (either way), at
  // most `max_hops` of them; nullopt when no such path joins them.
  std::optional<Pose> relative_pose(const Uuid& from, const Uuid& to, size_t max_hops) const;

  // Extracts and quantises a frame, with 3D points from a depth image (metres, CV_32F, or
  // CV_16U in millimetres) when one is given.
  View make_view(const cv::Mat& gray, const Intrinsics& camera, const cv::Mat* depth, Timing* timing) const;

  const Vocabulary& vocabulary() const { return *vocab_; }
  const std::shared_ptr<const Vocabulary>& shared_vocabulary() const { return vocab_; }
  const FeatureParams& feature_params() const { return features_; }
  const LocaliserParams& params() const { return params_; }

 private:
  std::shared_ptr<const Vocabulary> vocab_;
  FeatureParams features_;
  LocaliserParams params_;
  Database db_;
  std::vector<Uuid> ids_;
  std::vector<View> views_;
  std::unordered_map<Uuid, uint32_t, UuidHash> index_;
  // Edges either way: (other, pose of other in this node's frame).
  std::unordered_map<Uuid, std::vector<std::pair<Uuid, Pose>>, UuidHash> adjacent_;
};

// Γ_M's matcher on this localiser: candidates from the inverted index above min_bow_score (a
// threshold, never a top-k, so a pair's verdict depends on the two nodes alone), verification
// with the smaller id as the query. Nodes without a camera (written as JSON by hand) are
// verified as the descriptor matcher does (rigid 3D over landmarks, or 2D similarity).
//
// Pairs outside the product neighbourhood (LocaliserParams::product_hops) are not candidates.
std::unique_ptr<Matcher> make_localiser_matcher(std::shared_ptr<const Vocabulary> vocab, LocaliserParams params = {},
                                                DescriptorMatcherParams fallback = {});

}  // namespace xmap::vision
