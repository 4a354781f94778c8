#include "xmap/vision/localiser.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <thread>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include "xmap/model/codec.h"

namespace xmap::vision {

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

inline uint32_t hamming(const uint8_t* a, const uint8_t* b) {
  uint64_t x[4], y[4];
  std::memcpy(x, a, 32);
  std::memcpy(y, b, 32);
  return static_cast<uint32_t>(__builtin_popcountll(x[0] ^ y[0]) + __builtin_popcountll(x[1] ^ y[1]) +
                               __builtin_popcountll(x[2] ^ y[2]) + __builtin_popcountll(x[3] ^ y[3]));
}

cv::Matx33d camera_matrix(const Intrinsics& k) { return {k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1}; }

Pose pose_from(const cv::Matx33d& R, const cv::Vec3d& t) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = R(i, j);
  Pose p;
  p.rotation = Eigen::Quaterniond(r).normalized();
  if (p.rotation.w() < 0) p.rotation.coeffs() = -p.rotation.coeffs();  // one sign for one rotation
  p.translation = Eigen::Vector3d(t[0], t[1], t[2]);
  return p;
}

// Sampson distance squared of a correspondence under F (pixels of both images).
double sampson2(const cv::Matx33d& F, const cv::Point2f& a, const cv::Point2f& b) {
  cv::Vec3d x1(a.x, a.y, 1), x2(b.x, b.y, 1);
  cv::Vec3d Fx1 = F * x1, Ftx2 = F.t() * x2;
  double e = x2.dot(Fx1);
  double d = Fx1[0] * Fx1[0] + Fx1[1] * Fx1[1] + Ftx2[0] * Ftx2[0] + Ftx2[1] * Ftx2[1];
  return d > 0 ? e * e / d : std::numeric_limits<double>::infinity();
}

uint32_t count_epipolar(const cv::Matx33d& F, const std::vector<cv::Point2f>& a, const std::vector<cv::Point2f>& b,
                        double err) {
  uint32_t n = 0;
  for (size_t i = 0; i < a.size(); ++i) n += sampson2(F, a[i], b[i]) <= err * err;
  return n;
}

uint32_t count_homography(const cv::Matx33d& H, const std::vector<cv::Point2f>& a, const std::vector<cv::Point2f>& b,
                          double err) {
  uint32_t n = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    cv::Vec3d p = H * cv::Vec3d(a[i].x, a[i].y, 1);
    if (!(std::abs(p[2]) > 1e-12)) continue;
    double dx = p[0] / p[2] - b[i].x, dy = p[1] / p[2] - b[i].y;
    n += dx * dx + dy * dy <= err * err;
  }
  return n;
}

uint32_t count_reprojection(const std::vector<cv::Point3f>& obj, const std::vector<cv::Point2f>& img,
                            const cv::Matx33d& K, const cv::Matx33d& R, const cv::Vec3d& t, double err) {
  uint32_t n = 0;
  for (size_t i = 0; i < obj.size(); ++i) {
    cv::Vec3d X = R * cv::Vec3d(obj[i].x, obj[i].y, obj[i].z) + t;
    if (!(X[2] > 1e-6)) continue;
    double u = K(0, 0) * X[0] / X[2] + K(0, 2), v = K(1, 1) * X[1] / X[2] + K(1, 2);
    double dx = u - img[i].x, dy = v - img[i].y;
    n += dx * dx + dy * dy <= err * err;
  }
  return n;
}

// Descriptor matches query -> ref under shared direct-index nodes: nearest neighbour within
// max_distance passing the ratio test, one query feature per ref feature (the closer wins,
// ties to the lower query index).
std::vector<std::pair<uint32_t, uint32_t>> match_features(const View& q, const View& r, const LocaliserParams& p) {
  std::vector<std::pair<uint32_t, uint32_t>> out;
  const auto& qn = q.direct.nodes;
  const auto& rn = r.direct.nodes;
  const uint8_t* qd = q.features.descriptors.data();
  const uint8_t* rd = r.features.descriptors.data();
  std::vector<uint32_t> best_for_ref_dist;
  std::vector<std::pair<uint32_t, uint32_t>> cand;  // (query, ref)
  std::vector<uint32_t> cand_dist;
  size_t i = 0, j = 0;
  while (i < qn.size() && j < rn.size()) {
    if (qn[i].first < rn[j].first) {
      ++i;
    } else if (rn[j].first < qn[i].first) {
      ++j;
    } else {
      for (uint32_t qi : qn[i].second) {
        uint32_t best = std::numeric_limits<uint32_t>::max(), second = best, arg = 0;
        for (uint32_t ri : rn[j].second) {
          uint32_t d = hamming(qd + size_t{qi} * 32, rd + size_t{ri} * 32);
          if (d < best) {
            second = best;
            best = d;
            arg = ri;
          } else if (d < second) {
            second = d;
          }
        }
        if (best > p.max_distance) continue;
        if (second != std::numeric_limits<uint32_t>::max() && !(static_cast<float>(best) < p.ratio * static_cast<float>(second)))
          continue;
        cand.emplace_back(qi, arg);
        cand_dist.push_back(best);
      }
      ++i;
      ++j;
    }
  }
  // One-to-one: keep, per ref feature, the closest query feature.
  std::vector<size_t> order(cand.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    if (cand[a].second != cand[b].second) return cand[a].second < cand[b].second;
    if (cand_dist[a] != cand_dist[b]) return cand_dist[a] < cand_dist[b];
    return cand[a].first < cand[b].first;
  });
  for (size_t k = 0; k < order.size(); ++k)
    if (k == 0 || cand[order[k]].second != cand[order[k - 1]].second) out.push_back(cand[order[k]]);
  std::sort(out.begin(), out.end());
  return out;
}

bool finite3(const Eigen::Vector3f& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

// PnP of `img` keypoints (camera K) against `obj` 3D points; p_img = R p_obj + t.
std::optional<std::pair<uint32_t, Pose>> solve_pnp(const std::vector<cv::Point3f>& obj,
                                                   const std::vector<cv::Point2f>& img, const Intrinsics& camera,
                                                   const LocaliserParams& p) {
  if (obj.size() < std::max<size_t>(6, p.min_inliers)) return std::nullopt;
  cv::Matx33d K = camera_matrix(camera);
  cv::Mat rvec, tvec;
  std::vector<int> inl;
  // A candidate is accepted at min_inliers, so RANSAC needs only the iterations that find an
  // all-inlier sample (AP3P: 4 points) with ransac_confidence when that share of the points
  // are inliers; a view with a greater share finds it sooner. A failing candidate (a
  // look-alike, most of the index's candidates in a big map) ran all ransac_iterations before:
  // against 20,000 nodes 2.49 ms each, 0.85 ms so (bench_localise).
  const double w = double(p.min_inliers) / double(obj.size());
  const double need = w > 0 ? std::ceil(std::log(1 - p.ransac_confidence) / std::log(1 - std::pow(w, 4)))
                            : double(p.ransac_iterations);
  const int iterations = static_cast<int>(std::clamp(need, 1.0, double(p.ransac_iterations)));
  bool ok = cv::solvePnPRansac(obj, img, K, cv::noArray(), rvec, tvec, false, iterations,
                               p.reprojection_error, p.ransac_confidence, inl, cv::SOLVEPNP_AP3P);
  if (!ok || inl.size() < 6) return std::nullopt;
  std::vector<cv::Point3f> o2;
  std::vector<cv::Point2f> i2;
  for (int k : inl) {
    o2.push_back(obj[static_cast<size_t>(k)]);
    i2.push_back(img[static_cast<size_t>(k)]);
  }
  cv::solvePnPRefineLM(o2, i2, K, cv::noArray(), rvec, tvec);
  cv::Matx33d R;
  cv::Rodrigues(rvec, R);
  cv::Vec3d t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  if (!std::isfinite(t[0]) || !std::isfinite(t[1]) || !std::isfinite(t[2])) return std::nullopt;
  uint32_t n = count_reprojection(obj, img, K, R, t, p.reprojection_error);
  return std::make_pair(n, pose_from(R, t));
}

}  // namespace

Intrinsics Intrinsics::guess(int width, int height) {
  Intrinsics k;
  k.fx = k.fy = 1.2 * std::max(width, height);
  k.cx = width / 2.0;
  k.cy = height / 2.0;
  k.width = width;
  k.height = height;
  k.calibrated = false;
  return k;
}

Result<Intrinsics> Intrinsics::load(const std::string& path) {
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) return Error(Code::invalid, "cannot read calibration '{}'", path);
  } catch (const cv::Exception& e) {
    return Error(Code::invalid, "calibration '{}' is not OpenCV YAML/XML: {}", path, e.what());
  }
  cv::Mat K;
  try {
    fs["camera_matrix"] >> K;
  } catch (const cv::Exception&) {
    K.release();
  }
  if (K.empty() || K.rows != 3 || K.cols != 3)
    return Error(Code::invalid, "calibration '{}': no 3x3 'camera_matrix'", path);
  K.convertTo(K, CV_64F);
  Intrinsics k;
  k.fx = K.at<double>(0, 0);
  k.fy = K.at<double>(1, 1);
  k.cx = K.at<double>(0, 2);
  k.cy = K.at<double>(1, 2);
  k.calibrated = true;
  if (!fs["image_width"].empty()) fs["image_width"] >> k.width;
  if (!fs["image_height"].empty()) fs["image_height"] >> k.height;
  if (!k.valid() || !(k.fx < 1e6 && k.fy < 1e6) || K.at<double>(0, 1) != 0 || K.at<double>(1, 0) != 0 ||
      K.at<double>(2, 0) != 0 || K.at<double>(2, 1) != 0 || K.at<double>(2, 2) != 1)
    return Error(Code::invalid, "calibration '{}': camera_matrix is not a pinhole [fx 0 cx; 0 fy cy; 0 0 1]", path);
  return k;
}

void set_node_intrinsics(Node& node, const Intrinsics& k) {
  node.quality["camera_fx"] = k.fx;
  node.quality["camera_fy"] = k.fy;
  node.quality["camera_cx"] = k.cx;
  node.quality["camera_cy"] = k.cy;
  if (!k.calibrated) node.quality["camera_guessed"] = 1;
}

std::optional<Intrinsics> node_intrinsics(const Node& node) {
  auto get = [&](const char* key) -> std::optional<double> {
    auto it = node.quality.find(key);
    if (it == node.quality.end()) return std::nullopt;
    return it->second;
  };
  auto fx = get("camera_fx"), fy = get("camera_fy"), cx = get("camera_cx"), cy = get("camera_cy");
  if (!fx || !fy || !cx || !cy) return std::nullopt;
  Intrinsics k;
  k.fx = *fx;
  k.fy = *fy;
  k.cx = *cx;
  k.cy = *cy;
  k.calibrated = !get("camera_guessed");
  if (!k.valid()) return std::nullopt;
  return k;
}

const char* geometry_name(Geometry g) {
  switch (g) {
    case Geometry::none: return "none";
    case Geometry::pnp: return "pnp";
    case Geometry::essential: return "essential";
    case Geometry::fundamental: return "fundamental";
    case Geometry::homography: return "homography";
    case Geometry::rigid: return "rigid";
  }
  return "?";
}

void quantise(View& view, const Vocabulary& vocab, const LocaliserParams& p) {
  vocab.transform(view.features.descriptors, &view.bow, &view.direct, p.direct_levels_up);
}

View node_view(const Node& node, const Vocabulary& vocab, const LocaliserParams& p) {
  View v;
  if (node.descriptors.size == kDescriptorBytes && node.keypoints.size() == node.descriptors.count()) {
    v.features.keypoints = node.keypoints;
    v.features.descriptors = node.descriptors.data;
    if (!node.landmarks.empty()) {
      const float nan = std::numeric_limits<float>::quiet_NaN();
      v.points.assign(node.keypoints.size(), Eigen::Vector3f(nan, nan, nan));
      for (const Landmark& l : node.landmarks)
        if (l.keypoint < v.points.size()) v.points[l.keypoint] = l.position;
    }
  }
  if (auto k = node_intrinsics(node)) v.camera = *k;
  quantise(v, vocab, p);
  return v;
}

Verification verify(const View& query, const View& ref, const LocaliserParams& p) {
  Verification out;
  auto pairs = match_features(query, ref, p);
  out.matches = static_cast<uint32_t>(pairs.size());
  if (pairs.size() < p.min_inliers) return out;
  const bool qcam = query.camera.valid(), rcam = ref.camera.valid();

  // Metric: the reference's landmarks seen by the query's keypoints, or the other way round.
  auto try_pnp = [&](bool ref_points) -> bool {
    const View& pts = ref_points ? ref : query;
    const View& img = ref_points ? query : ref;
    if (!pts.has_points() || !img.camera.valid()) return false;
    std::vector<cv::Point3f> obj;
    std::vector<cv::Point2f> px;
    for (auto [qi, ri] : pairs) {
      uint32_t pi = ref_points ? ri : qi, ii = ref_points ? qi : ri;
      const Eigen::Vector3f& X = pts.points[pi];
      if (!finite3(X) || !(X.z() > 0)) continue;
      obj.emplace_back(X.x(), X.y(), X.z());
      px.emplace_back(img.features.keypoints[ii].x(), img.features.keypoints[ii].y());
    }
    auto r = solve_pnp(obj, px, img.camera, p);
    if (!r || r->first < out.inliers) return false;
    if (!(r->second.translation.norm() <= p.max_offset)) return false;
    out.inliers = r->first;
    out.geometry = Geometry::pnp;
    out.metric = true;
    // ref_points: p_query = R p_ref + t is the ref's pose in the query's frame; invert.
    out.pose = ref_points ? inverse(r->second) : r->second;
    return true;
  };
  bool metric = try_pnp(true);
  if (!metric || out.inliers < p.min_inliers) metric = try_pnp(false) || metric;
  // Where either side has 3D points the metric test is the test: two-view geometry would only
  // accept what PnP refused, at many times its cost (the five-point solver).
  if ((query.has_points() && ref.camera.valid()) || (ref.has_points() && query.camera.valid())) return out;

  // Two views: the essential matrix when both cameras are calibrated, else the fundamental
  // matrix; a homography where the scene is planar.
  std::vector<cv::Point2f> a, b;
  a.reserve(pairs.size());
  b.reserve(pairs.size());
  for (auto [qi, ri] : pairs) {
    a.emplace_back(query.features.keypoints[qi].x(), query.features.keypoints[qi].y());
    b.emplace_back(ref.features.keypoints[ri].x(), ref.features.keypoints[ri].y());
  }
  Verification two;
  two.matches = out.matches;
  const double err = p.epipolar_error;
  cv::Matx33d F;
  bool have_f = false;
  if (qcam && rcam && query.camera.calibrated && ref.camera.calibrated) {
    cv::Matx33d Kq = camera_matrix(query.camera), Kr = camera_matrix(ref.camera);
    std::vector<cv::Point2f> an, bn;
    cv::undistortPoints(a, an, Kq, cv::noArray());
    cv::undistortPoints(b, bn, Kr, cv::noArray());
    const double f = 0.25 * (query.camera.fx + query.camera.fy + ref.camera.fx + ref.camera.fy);
    cv::Mat E = cv::findEssentialMat(an, bn, cv::Matx33d::eye(), cv::RANSAC, p.ransac_confidence, err / f,
                                     static_cast<int>(p.ransac_iterations));
    if (E.rows >= 3 && E.rows % 3 == 0 && E.cols == 3) {
      E = E.rowRange(0, 3).clone();  // the first of several solutions
      cv::Matx33d Em;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) Em(i, j) = E.at<double>(i, j);
      F = Kr.inv().t() * Em * Kq.inv();
      have_f = true;
      cv::Mat R, t;
      cv::recoverPose(E, an, bn, cv::Matx33d::eye(), R, t);
      cv::Matx33d Rm;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) Rm(i, j) = R.at<double>(i, j);
      // p_ref = R p_query + t: the query's pose in the ref's frame, up to scale.
      two.pose = pose_from(Rm, cv::Vec3d(t.at<double>(0), t.at<double>(1), t.at<double>(2)));
      two.geometry = Geometry::essential;
    }
  } else {
    cv::Mat Fm = cv::findFundamentalMat(a, b, cv::FM_RANSAC, err, p.ransac_confidence);
    if (Fm.rows == 3 && Fm.cols == 3) {
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) F(i, j) = Fm.at<double>(i, j);
      have_f = true;
      two.geometry = Geometry::fundamental;
      if (qcam && rcam) {
        cv::Matx33d Kq = camera_matrix(query.camera), Kr = camera_matrix(ref.camera);
        cv::Matx33d E = Kr.t() * F * Kq;
        std::vector<cv::Point2f> an, bn;
        cv::undistortPoints(a, an, Kq, cv::noArray());
        cv::undistortPoints(b, bn, Kr, cv::noArray());
        cv::Mat R, t;
        cv::recoverPose(cv::Mat(E), an, bn, cv::Matx33d::eye(), R, t);
        cv::Matx33d Rm;
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) Rm(i, j) = R.at<double>(i, j);
        two.pose = pose_from(Rm, cv::Vec3d(t.at<double>(0), t.at<double>(1), t.at<double>(2)));
      }
    }
  }
  if (have_f) two.inliers = count_epipolar(F, a, b, err);
  cv::Mat H = cv::findHomography(a, b, cv::RANSAC, p.reprojection_error, cv::noArray(),
                                 static_cast<int>(p.ransac_iterations) * 4, p.ransac_confidence);
  if (H.rows == 3 && H.cols == 3) {
    cv::Matx33d Hm;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) Hm(i, j) = H.at<double>(i, j);
    uint32_t hn = count_homography(Hm, a, b, p.reprojection_error);
    if (hn >= p.min_inliers && static_cast<float>(hn) >= p.planar_ratio * static_cast<float>(two.inliers)) {
      two.inliers = hn;
      two.geometry = Geometry::homography;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) two.homography(i, j) = Hm(i, j);
      two.pose = Pose{};
      if (qcam && rcam) {
        cv::Matx33d Hn = camera_matrix(ref.camera).inv() * Hm * camera_matrix(query.camera);
        std::vector<cv::Mat> Rs, ts, ns;
        int n = cv::decomposeHomographyMat(Hn, cv::Matx33d::eye(), Rs, ts, ns);
        // The plane faces the query camera: its normal points back towards it (n_z < 0 in
        // OpenCV's convention for points in front). Among those, the smallest rotation.
        int pick = -1;
        double best = std::numeric_limits<double>::infinity();
        for (int s = 0; s < n; ++s) {
          if (ns[static_cast<size_t>(s)].at<double>(2) > 0) continue;
          cv::Mat rv;
          cv::Rodrigues(Rs[static_cast<size_t>(s)], rv);
          double ang = cv::norm(rv);
          if (ang < best) best = ang, pick = s;
        }
        if (pick >= 0) {
          cv::Matx33d Rm;
          const cv::Mat& R = Rs[static_cast<size_t>(pick)];
          const cv::Mat& t = ts[static_cast<size_t>(pick)];
          for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) Rm(i, j) = R.at<double>(i, j);
          cv::Vec3d tv(t.at<double>(0), t.at<double>(1), t.at<double>(2));
          double nrm = cv::norm(tv);
          if (nrm > 1e-12) tv /= nrm;
          two.pose = pose_from(Rm, tv);
        }
      }
    }
  }
  if (two.inliers > out.inliers || out.geometry == Geometry::none) return two;
  return out;
}

Localiser::Localiser(std::shared_ptr<const Vocabulary> vocab, FeatureParams features, LocaliserParams params)
    : vocab_(std::move(vocab)), features_(features), params_(params), db_(vocab_->words()) {}

void Localiser::add(const Node& node) {
  if (index_.count(node.id)) return;
  View v = node_view(node, *vocab_, params_);
  db_.add(v.bow);  // entry i is views_[i]
  index_.emplace(node.id, static_cast<uint32_t>(views_.size()));
  for (const Edge& e : node.edges) {
    if (e.to == node.id) continue;
    adjacent_[node.id].emplace_back(e.to, e.pose);
    adjacent_[e.to].emplace_back(node.id, inverse(e.pose));
  }
  ids_.push_back(node.id);
  views_.push_back(std::move(v));
}

View Localiser::make_view(const cv::Mat& gray, const Intrinsics& camera, const cv::Mat* depth, Timing* timing) const {
  auto t0 = Clock::now();
  View v;
  v.features = extract(gray, features_);
  v.camera = camera;
  if (depth && !depth->empty()) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    v.points.assign(v.features.count(), Eigen::Vector3f(nan, nan, nan));
    for (uint32_t i = 0; i < v.features.count(); ++i) {
      int u = static_cast<int>(std::lround(v.features.keypoints[i].x()));
      int w = static_cast<int>(std::lround(v.features.keypoints[i].y()));
      if (u < 0 || w < 0 || u >= depth->cols || w >= depth->rows) continue;
      double d = depth->type() == CV_16U ? depth->at<uint16_t>(w, u) * 1e-3 : depth->at<float>(w, u);
      if (!(d > 0) || !std::isfinite(d)) continue;
      double x = (v.features.keypoints[i].x() - camera.cx) / camera.fx;
      double y = (v.features.keypoints[i].y() - camera.cy) / camera.fy;
      v.points[i] = Eigen::Vector3f(static_cast<float>(x * d), static_cast<float>(y * d), static_cast<float>(d));
    }
  }
  quantise(v, *vocab_, params_);
  if (timing) timing->extract_ms = ms_since(t0);
  return v;
}

std::vector<Uuid> Localiser::neighbours(const Uuid& id) const {
  std::vector<Uuid> out;
  if (auto it = adjacent_.find(id); it != adjacent_.end()) {
    for (const auto& [other, pose] : it->second) out.push_back(other);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
  }
  return out;
}

std::optional<Pose> Localiser::relative_pose(const Uuid& from, const Uuid& to, size_t max_hops) const {
  if (from == to) return Pose{};
  // Breadth first, neighbours by id: the same path on every run.
  std::map<Uuid, Pose> reached{{from, Pose{}}};
  std::vector<Uuid> frontier{from};
  for (size_t hop = 0; hop < max_hops && !frontier.empty(); ++hop) {
    std::vector<Uuid> next;
    for (const Uuid& n : frontier) {
      auto it = adjacent_.find(n);
      if (it == adjacent_.end()) continue;
      std::vector<std::pair<Uuid, Pose>> edges = it->second;
      std::sort(edges.begin(), edges.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
      for (const auto& [other, pose] : edges) {
        if (reached.count(other)) continue;
        Pose p = compose(reached.at(n), pose);
        if (other == to) return p;
        reached.emplace(other, p);
        next.push_back(other);
      }
    }
    frontier = std::move(next);
  }
  return std::nullopt;
}

Localisation Localiser::localise(const View& view, std::span<const Uuid> prior,
                                 const std::function<bool(const Uuid&, const Pose&)>& accept) const {
  Localisation out;
  auto t0 = Clock::now();
  // The prior first, in the caller's order, each once.
  std::vector<Database::Hit> hits;
  std::vector<uint32_t> seen;
  for (const Uuid& n : prior) {
    auto it = index_.find(n);
    if (it == index_.end() || std::find(seen.begin(), seen.end(), it->second) != seen.end()) continue;
    seen.push_back(it->second);
    hits.push_back({it->second, Vocabulary::score(view.bow, views_[it->second].bow)});
  }
  // Then the index: walked for the heaviest words, the candidates scored exactly.
  BowVector heavy = view.bow;
  if (heavy.words.size() > params_.query_words) {
    std::vector<std::pair<WordId, float>> w = heavy.words;
    std::nth_element(w.begin(), w.begin() + params_.query_words, w.end(), [](const auto& x, const auto& y) {
      return x.second != y.second ? x.second > y.second : x.first < y.first;
    });
    w.resize(params_.query_words);
    std::sort(w.begin(), w.end());
    heavy.words = std::move(w);
  }
  std::vector<Database::Hit> found = db_.query(heavy, size_t{params_.max_candidates} * 4, 0.0f);
  for (auto& h : found) h.score = Vocabulary::score(view.bow, views_[h.entry].bow);
  std::sort(found.begin(), found.end(), [](const Database::Hit& x, const Database::Hit& y) {
    return x.score != y.score ? x.score > y.score : x.entry < y.entry;
  });
  size_t taken = 0;
  for (const auto& h : found) {
    if (taken == params_.max_candidates || h.score < params_.min_bow_score) break;
    ++taken;
    if (std::find(seen.begin(), seen.end(), h.entry) != seen.end()) continue;
    seen.push_back(h.entry);
    hits.push_back(h);
  }
  for (const auto& h : hits) out.best_score = std::max(out.best_score, h.score);
  if (!found.empty()) out.best_score = std::max(out.best_score, found.front().score);
  out.timing.query_ms = ms_since(t0);
  auto t1 = Clock::now();
  // Candidates in the index's order (best appearance first, then the prior's neighbours); the
  // first that geometry accepts is the place, as a relocaliser does: a verified pose is the
  // answer, and verifying the rest would only cost time.
  for (const auto& h : hits) {
    Verification v = verify(view, views_[h.entry], params_);
    ++out.candidates;
    if (v.inliers < params_.min_inliers) continue;
    if (accept && !accept(ids_[h.entry], v.pose)) continue;
    out.ok = true;
    out.node = ids_[h.entry];
    out.inliers = v.inliers;
    out.score = h.score;
    out.pose = v.pose;
    out.geometry = v.geometry;
    out.metric = v.metric;
    break;
  }
  out.timing.verify_ms = ms_since(t1);
  return out;
}

namespace {

// "NAME/NN" with NN one or more digits: (NAME, NN).
std::optional<std::pair<std::string_view, long>> street_block(const std::optional<std::string>& label) {
  if (!label) return std::nullopt;
  std::string_view s = *label;
  size_t slash = s.rfind('/');
  if (slash == std::string_view::npos || slash == 0 || slash + 1 == s.size() || s.size() - slash > 10) return std::nullopt;
  long n = 0;
  for (char c : s.substr(slash + 1)) {
    if (c < '0' || c > '9') return std::nullopt;
    n = n * 10 + (c - '0');
  }
  return std::make_pair(s.substr(0, slash), n);
}

}  // namespace

bool within_products(const std::optional<std::string>& a, const std::optional<std::string>& b, int hops) {
  if (hops < 0) return true;
  auto x = street_block(a), y = street_block(b);
  if (!x || !y) return true;
  return x->first == y->first && std::abs(x->second - y->second) <= hops;
}

namespace {

class LocaliserMatcher final : public Matcher {
 public:
  LocaliserMatcher(std::shared_ptr<const Vocabulary> vocab, LocaliserParams p, DescriptorMatcherParams fb)
      : vocab_(std::move(vocab)), p_(p), fallback_(fb) {}
  std::string name() const override { return "localiser"; }

  Result<std::vector<MatchPair>> match(std::span<const Node> a, std::span<const Node> b, MatcherStats* stats) override {
    auto t0 = Clock::now();
    std::vector<View> va(a.size()), vb(b.size());
    parallel(a.size() + b.size(), [&](size_t i) {
      if (i < a.size())
        va[i] = node_view(a[i], *vocab_, p_);
      else
        vb[i - a.size()] = node_view(b[i - a.size()], *vocab_, p_);
    });
    Database db(vocab_->words());
    for (const View& v : vb) db.add(v.bow);
    struct Cand {
      size_t a, b;
      float score;
    };
    std::vector<Cand> cands;
    for (size_t i = 0; i < a.size(); ++i)
      for (const auto& h : db.query(va[i].bow, 0, p_.min_bow_score))
        if (within_products(a[i].product, b[h.entry].product, p_.product_hops)) cands.push_back({i, h.entry, h.score});
    auto t1 = Clock::now();
    std::vector<std::optional<MatchPair>> verdicts(cands.size());
    parallel(cands.size(), [&](size_t k) {
      const Cand& c = cands[k];
      const Node &na = a[c.a], &nb = b[c.b];
      if (na.id == nb.id) return;
      const bool a_small = na.id < nb.id;
      const View& vs = a_small ? va[c.a] : vb[c.b];
      const View& vg = a_small ? vb[c.b] : va[c.a];
      if (!vs.camera.valid() || !vg.camera.valid()) {
        if (auto m = verify_pair(na, nb, fallback_)) {
          m->a = c.a;
          m->b = c.b;
          verdicts[k] = *m;
        }
        return;
      }
      // The great node is the query: its pose in the small one's frame is the pair's pose.
      Verification v = verify(vg, vs, p_);
      if (v.inliers < p_.min_inliers) return;
      if (v.metric && !(v.pose.translation.norm() <= p_.same_place)) return;
      if (float(v.inliers) < p_.pair_inlier_ratio * float(v.matches)) return;
      MatchPair m;
      m.a = c.a;
      m.b = c.b;
      m.score = c.score;
      m.inliers = v.inliers;
      m.pose = v.pose;
      verdicts[k] = m;
    });
    std::vector<MatchPair> out;
    for (auto& v : verdicts)
      if (v) out.push_back(*v);
    std::sort(out.begin(), out.end(), [](const MatchPair& x, const MatchPair& y) {
      return x.a != y.a ? x.a < y.a : x.b < y.b;
    });
    if (stats) {
      stats->candidates += cands.size();
      stats->accepted += out.size();
      stats->candidate_seconds += std::chrono::duration<double>(t1 - t0).count();
      stats->verify_seconds += std::chrono::duration<double>(Clock::now() - t1).count();
    }
    return out;
  }

 private:
  template <typename F>
  static void parallel(size_t n, F&& f) {
    unsigned threads = std::max(1u, std::min(4u, std::thread::hardware_concurrency()));
    if (n < 64 || threads == 1) {
      for (size_t i = 0; i < n; ++i) f(i);
      return;
    }
    std::vector<std::thread> pool;
    for (unsigned t = 0; t < threads; ++t)
      pool.emplace_back([&, t] {
        for (size_t i = t; i < n; i += threads) f(i);
      });
    for (auto& th : pool) th.join();
  }

  std::shared_ptr<const Vocabulary> vocab_;
  LocaliserParams p_;
  DescriptorMatcherParams fallback_;
};

}  // namespace

std::unique_ptr<Matcher> make_localiser_matcher(std::shared_ptr<const Vocabulary> vocab, LocaliserParams params,
                                                DescriptorMatcherParams fallback) {
  return std::make_unique<LocaliserMatcher>(std::move(vocab), params, fallback);
}

}  // namespace xmap::vision
