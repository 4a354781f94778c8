#include "xmap/vision/ebn.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "xmap/model/codec.h"

namespace xmap::vision {

namespace {
constexpr const char* kTruthKeys[7] = {"truth_tx", "truth_ty", "truth_tz", "truth_qw", "truth_qx", "truth_qy", "truth_qz"};
}  // namespace

void set_truth(std::map<std::string, double>& quality, const Pose& p) {
  const double v[7] = {p.translation.x(), p.translation.y(), p.translation.z(), p.rotation.w(),
                       p.rotation.x(),    p.rotation.y(),    p.rotation.z()};
  for (int i = 0; i < 7; ++i) quality[kTruthKeys[i]] = v[i];
}

std::optional<Pose> truth_of(const std::map<std::string, double>& quality) {
  double v[7];
  for (int i = 0; i < 7; ++i) {
    auto it = quality.find(kTruthKeys[i]);
    if (it == quality.end()) return std::nullopt;
    v[i] = it->second;
  }
  Pose p;
  p.translation = Eigen::Vector3d(v[0], v[1], v[2]);
  p.rotation = Eigen::Quaterniond(v[3], v[4], v[5], v[6]).normalized();
  return p;
}

Foray::Foray(const Localiser& localiser, ExperienceOptions options,
             std::function<std::vector<Uuid>(const Uuid&)> neighbours)
    : loc_(localiser),
      own_(localiser.shared_vocabulary(), localiser.feature_params(), localiser.params()),
      opt_(std::move(options)),
      neighbours_(std::move(neighbours)) {}

Uuid Foray::new_id() {
  // A stream of ids from (seed, agent): a rerun of the same foray records the same patch.
  uint32_t h = 2166136261u;  // FNV-1a: the same on every machine, unlike std::hash
  for (unsigned char c : opt_.agent) h = (h ^ c) * 16777619u;
  std::seed_seq seq{static_cast<uint32_t>(opt_.seed), static_cast<uint32_t>(opt_.seed >> 32), h,
                    static_cast<uint32_t>(counter_++)};
  std::mt19937_64 rng(seq);
  return Uuid::random(rng);
}

FrameOutcome Foray::step(ForayFrame frame) {
  FrameOutcome out;
  out.name = frame.name;
  // Odometry: given, else visual odometry against the previous frame (metric where depth
  // gave 3D points; otherwise up to scale, taken as unit length).
  std::optional<uint32_t> vo_inliers;  // of the visual odometry from the previous frame
  if (frame.odometry) {
    out.odometry = *frame.odometry;
  } else if (previous_) {
    Verification v = verify(frame.view, *previous_, loc_.params());
    vo_inliers = v.inliers;
    if (v.inliers >= loc_.params().min_inliers) {
      out.odometry = v.pose;
      out.odometry_metric = v.metric;
    } else {
      out.odometry_metric = false;  // lost: assume standing still rather than invent motion
    }
  }
  // γ under the inliers policy is the quality of egomotion estimation at a node (the paper's
  // "stereo match inlier counts on the map frames"): the inliers of the visual odometry
  // between its frame and a neighbouring one. Measured here, even when odometry was given,
  // but only for frames that become nodes.
  auto egomotion_inliers = [&]() -> double {
    if (!vo_inliers) vo_inliers = verify(frame.view, *previous_, loc_.params()).inliers;
    return static_cast<double>(*vo_inliers);
  };
  // A node at the first frame had no frame before it: the step out of it counts.
  if (vo_pending_ && previous_) added_[*vo_pending_].quality["vo_inliers"] = egomotion_inliers();
  vo_pending_.reset();
  const bool first = !previous_;
  out.travelled = out.odometry.translation.norm();
  anchor_from_current_ = compose(anchor_from_current_, out.odometry);
  last_from_current_ = compose(last_from_current_, out.odometry);
  since_localised_ += out.travelled;
  since_anchor_ += out.travelled;

  std::vector<Uuid> prior, prior_own;
  if (anchor_) {
    if (auto it = added_index_.find(*anchor_); it != added_index_.end()) {
      prior_own.push_back(*anchor_);
      for (const Edge& e : added_[it->second].edges) (added_index_.count(e.to) ? prior_own : prior).push_back(e.to);
      for (const Uuid& n : own_.neighbours(*anchor_)) prior_own.push_back(n);
    } else {
      prior.push_back(*anchor_);
      for (const Uuid& n : loc_.neighbours(*anchor_)) prior.push_back(n);
      if (neighbours_)
        for (const Uuid& n : neighbours_(*anchor_)) prior.push_back(n);
    }
  }
  std::function<bool(const Uuid&, const Pose&)> gate;
  if (last_) gate = gate_from(loc_, *last_, last_from_current_, since_localised_);
  out.localisation = loc_.localise(frame.view, prior, gate);
  Localisation own;
  // The robot following itself is gated too, from the node it was last at: a look-alike of
  // its own last experience would give the next new node an edge metres wrong, and the map
  // would keep it (a robot's own map then refuses true localisations along that edge).
  if (!out.localisation.ok && own_.size())
    own = own_.localise(frame.view, prior_own,
                        anchor_ ? gate_from(own_, *anchor_, anchor_from_current_, since_anchor_)
                                : std::function<bool(const Uuid&, const Pose&)>{});
  if (out.localisation.ok) {
    const Uuid m = out.localisation.node;
    out.node = m;
    ++visits_[m];
    // A new node of this foray learns where the map node it now sees is.
    if (anchor_) {
      if (auto it = added_index_.find(*anchor_); it != added_index_.end()) {
        Node& a = added_[it->second];
        bool have = std::any_of(a.edges.begin(), a.edges.end(), [&](const Edge& e) { return e.to == m; });
        if (!have) {
          Edge e;
          e.to = m;
          e.kind = EdgeKind::localisation;
          e.pose = compose(anchor_from_current_, inverse(out.localisation.pose));
          a.edges.push_back(e);
        }
      }
    }
    anchor_ = m;
    anchor_from_current_ = out.localisation.pose;
    since_anchor_ = 0;
    last_ = m;
    last_from_current_ = out.localisation.pose;
    dropouts_.push_back(since_localised_);
    since_localised_ = 0;
  } else if (own.ok) {
    out.own = true;
    out.node = own.node;
    anchor_ = own.node;
    anchor_from_current_ = own.pose;
    since_anchor_ = 0;
  } else if (opt_.record && frame.view.features.count() >= loc_.params().min_inliers) {
    Node n;
    n.id = new_id();
    n.agent = opt_.agent;
    n.time = frame.time;
    n.product = frame.product;
    n.quality = frame.quality;
    n.descriptors = to_descriptors(frame.view.features);
    n.keypoints = frame.view.features.keypoints;
    for (uint32_t i = 0; i < frame.view.points.size(); ++i) {
      const Eigen::Vector3f& p = frame.view.points[i];
      if (std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z()) && p.z() > 0)
        n.landmarks.push_back({i, p});
    }
    // γ under the inliers policy (and the market's price), unless the caller measured it.
    bool pending = false;
    if (!n.quality.count("vo_inliers")) {
      if (first)
        pending = true;  // 0 unless a next frame comes
      n.quality["vo_inliers"] = first ? 0.0 : egomotion_inliers();
    }
    // γ under the appearance policy: the paper's "appearance similarity (FAB-MAP match scores
    // from candidate to map)", the best tf-idf score of this frame against the map it failed
    // to localise in (0 in an empty map).
    if (!n.quality.count("appearance")) n.quality["appearance"] = static_cast<double>(out.localisation.best_score);
    set_node_intrinsics(n, frame.view.camera);
    if (anchor_) {
      Edge e;
      e.to = *anchor_;
      e.kind = added_index_.count(*anchor_) ? EdgeKind::odometry : EdgeKind::localisation;
      e.pose = inverse(anchor_from_current_);  // the anchor's pose in the new node's frame
      n.edges.push_back(e);
    }
    out.added = true;
    out.node = n.id;
    own_.add(n);
    if (pending) vo_pending_ = added_.size();
    added_index_[n.id] = added_.size();
    added_.push_back(std::move(n));
    anchor_ = out.node;
    anchor_from_current_ = Pose{};
    since_anchor_ = 0;
    // Recording an experience is not a localisation: the drop-out runs on.
  }
  out.dropout = since_localised_;
  outcomes_.push_back(out);
  previous_ = std::move(frame.view);
  return out;
}

std::function<bool(const Uuid&, const Pose&)> Foray::gate_from(const Localiser& graph, const Uuid& reference,
                                                             const Pose& reference_from_current,
                                                             double driven) const {
  if (driven > opt_.gate_reach) return {};
  return [this, &graph, reference, reference_from_current, driven](const Uuid& m, const Pose& current_in_m) {
    std::optional<Pose> reference_to_m = graph.relative_pose(reference, m, opt_.gate_hops);
    if (!reference_to_m) return true;  // nothing to compare with
    Pose predicted = compose(*reference_to_m, current_in_m);
    double off = (predicted.translation - reference_from_current.translation).norm();
    return off <= opt_.gate_error + opt_.gate_drift * driven;
  };
}

PatchInput Foray::patch() const {
  PatchInput p;
  size_t line = 1;
  for (const Node& n : added_) {
    Node c = n;
    std::sort(c.edges.begin(), c.edges.end(),
              [](const Edge& x, const Edge& y) { return x.to != y.to ? x.to < y.to : x.kind < y.kind; });
    p.inserts.push_back({std::move(c), line++});
  }
  for (const auto& [id, count] : visits_)
    if (!added_index_.count(id)) p.visits.push_back({id, count, line++, opt_.agent});
  return p;
}

std::vector<double> Foray::dropouts() const {
  std::vector<double> d = dropouts_;
  if (since_localised_ > 0 || d.empty()) d.push_back(since_localised_);
  return d;
}

}  // namespace xmap::vision
