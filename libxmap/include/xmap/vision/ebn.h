// Experience-Based Navigation (Churchill and Newman; Section III-A): a robot drives, localises
// every frame against its experience map, and records a new experience (node) only where it
// cannot localise. One foray becomes one patch: new nodes with odometry edges to where the
// robot last was, localisation edges from new nodes to the map nodes it then localised
// against, and path-memory visits for every node it localised against.
#pragma once

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "xmap/model/jsonl.h"
#include "xmap/vision/localiser.h"

namespace xmap::vision {

struct ForayFrame {
  View view;                     // made with Localiser::make_view
  std::string name;
  std::optional<Pose> odometry;  // this frame's pose in the previous frame's (p_prev = T p_this)
  std::optional<std::string> product;
  std::optional<double> time;
  // Extra figures for a new node (e.g. truth_*). A new node also gets "vo_inliers" (γ of the
  // inliers policy), the inliers of the visual odometry between its frame and the one before
  // (after, for a foray's first frame; 0 if there is none), unless this names one.
  std::map<std::string, double> quality;
};

// Ground truth kept with what a test bench records (record --truth, the fleet's logs): the
// world pose of the camera as the quality figures truth_tx, truth_ty, truth_tz, truth_qw,
// truth_qx, truth_qy, truth_qz.
void set_truth(std::map<std::string, double>& quality, const Pose& world_from_camera);
// The pose those figures hold (quaternion normalised); nullopt when one is missing.
std::optional<Pose> truth_of(const std::map<std::string, double>& quality);

struct FrameOutcome {
  std::string name;
  Localisation localisation;  // against the map as it stood before this foray
  bool own = false;           // failing that, localised against a node of this foray
  bool added = false;         // a new experience was recorded here
  Uuid node;                  // the node the robot is at: the matched one, or the new one
  Pose odometry;              // used for this step (given, or visual odometry)
  bool odometry_metric = true;
  double travelled = 0;       // metres since the previous frame
  double dropout = 0;         // metres on odometry alone since the last localisation
};

struct ExperienceOptions {
  std::string agent;
  // The odometry gate: within `gate_reach` metres of the last localisation, a localisation at
  // a node the graph joins to it (within `gate_hops` edges) must agree with odometry to
  // `gate_error` metres plus `gate_drift` of the distance driven; a look-alike place down the
  // street does not. Perceptual aliasing is the case it is for. The robot following its own
  // new experiences is gated the same way, from the node it was last at.
  double gate_reach = 40, gate_error = 2.0, gate_drift = 0.05;
  size_t gate_hops = 8;
  bool record = true;  // false: localise only (xmap localise)
  uint64_t seed = 0;   // new node ids: a UUID stream from this seed and the agent
};

// Drives one foray. Frames localise against the map as it stood (`localiser`, unchanged), and
// failing that against the experiences this foray has recorded so far (the robot following
// itself, which neither counts as localisation nor ends a drop-out). Not thread-safe.
class Foray {
 public:
  // `neighbours(id)`: the live graph neighbours of a map node (prior candidates); may be empty.
  Foray(const Localiser& localiser, ExperienceOptions options,
        std::function<std::vector<Uuid>(const Uuid&)> neighbours = {});

  FrameOutcome step(ForayFrame frame);

  // The patch so far: the new nodes (canonical) and the visits.
  PatchInput patch() const;
  const std::vector<FrameOutcome>& outcomes() const { return outcomes_; }
  // Drop-outs: metres driven on odometry alone between consecutive localisations (and from
  // the start, and to the end), the paper's metric.
  std::vector<double> dropouts() const;

 private:
  Uuid new_id();
  // The odometry gate from `reference` in `graph`, the current frame's pose in its frame by
  // odometry and the metres driven since; none beyond the gate's reach.
  std::function<bool(const Uuid&, const Pose&)> gate_from(const Localiser& graph, const Uuid& reference,
                                                          const Pose& reference_from_current, double driven) const;

  const Localiser& loc_;
  Localiser own_;
  ExperienceOptions opt_;
  std::function<std::vector<Uuid>(const Uuid&)> neighbours_;
  std::vector<FrameOutcome> outcomes_;
  std::vector<Node> added_;
  std::map<Uuid, size_t> added_index_;
  std::map<Uuid, uint64_t> visits_;
  std::optional<View> previous_;
  std::optional<size_t> vo_pending_;  // a node at the first frame awaits its "vo_inliers"
  std::optional<Uuid> anchor_;  // the node the robot was last at
  Pose anchor_from_current_;    // the current frame's pose in the anchor's frame
  double since_anchor_ = 0;     // metres driven since
  double since_localised_ = 0;
  // The odometry gate: the map node last localised against and the current frame's pose in
  // its frame by odometry since.
  std::optional<Uuid> last_;
  Pose last_from_current_;
  std::vector<double> dropouts_;
  uint64_t counter_ = 0;
};


}  // namespace xmap::vision
