// The localiser on imagery no one here made: opencv-doc's leuven pair (relative pose against
// the intrinsics given), graf1/graf3 (homography against H1to3p.xml), ViSP's cube sequence (map
// one part, localise the other) and vtest.avi (a place never seen, which must not localise).
// The data comes from Debian packages that scripts/install-deps.sh installs; a missing file
// fails the test.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "xmap/model/codec.h"
#include "xmap/vision/ebn.h"
#include "xmap/vision/frames.h"
#include "xmap/vision/localiser.h"
#include "xmap/world/world.h"

namespace xmap::vision {
namespace {

const std::string kOpencvData = "/usr/share/doc/opencv-doc/examples/data/";
const std::string kCube = "/usr/share/visp-images-data/ViSP-images/cube/";

std::string need(const std::string& path, const char* package) {
  if (!std::filesystem::exists(path))
    ADD_FAILURE() << path << " is missing: install the Debian package " << package << " (scripts/install-deps.sh)";
  return path;
}

std::shared_ptr<const Vocabulary> vocabulary() {
  static std::shared_ptr<const Vocabulary> v = [] {
    std::string path = XMAP_DEFAULT_VOCABULARY;
    std::ifstream in(path, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    auto parsed = Vocabulary::parse(bytes);
    if (!parsed.ok()) {
      ADD_FAILURE() << "default vocabulary " << path << ": " << parsed.status().message();
      return std::shared_ptr<const Vocabulary>();
    }
    return std::shared_ptr<const Vocabulary>(std::make_shared<Vocabulary>(std::move(parsed).value()));
  }();
  return v;
}

cv::Mat gray(const std::string& path) {
  cv::Mat m = cv::imread(path, cv::IMREAD_GRAYSCALE);
  EXPECT_FALSE(m.empty()) << path;
  return m;
}

View view_of(const cv::Mat& img, const Intrinsics& k, const LocaliserParams& p, uint32_t features = 2000) {
  View v;
  FeatureParams fp;
  fp.features = features;
  v.features = extract(img, fp);
  v.camera = k;
  quantise(v, *vocabulary(), p);
  return v;
}

TEST(Localiser, LeuvenRelativePoseAgreesWithAnIndependentEstimate) {
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  cv::Mat a = gray(need(kOpencvData + "leuvenA.jpg", "opencv-doc"));
  cv::Mat b = gray(need(kOpencvData + "leuvenB.jpg", "opencv-doc"));
  // The intrinsics the data gives (essential_mat_data.txt).
  Intrinsics k;
  k.fx = 651.4462353114224;
  k.fy = 653.7348054191838;
  k.cx = 376.27522319223914;
  k.cy = 280.1106539526218;
  k.calibrated = true;
  LocaliserParams p;
  View va = view_of(a, k, p), vb = view_of(b, k, p);
  Verification v = verify(vb, va, p);
  EXPECT_EQ(v.geometry, Geometry::essential);
  EXPECT_GE(v.inliers, p.min_inliers);
  // The reference: every descriptor against every other (no vocabulary), OpenCV's MAGSAC.
  cv::Ptr<cv::ORB> orb = cv::ORB::create(4000);
  std::vector<cv::KeyPoint> ka, kb;
  cv::Mat da, db;
  orb->detectAndCompute(a, cv::noArray(), ka, da);
  orb->detectAndCompute(b, cv::noArray(), kb, db);
  cv::BFMatcher bf(cv::NORM_HAMMING, true);
  std::vector<cv::DMatch> m;
  bf.match(db, da, m);
  std::vector<cv::Point2f> pb, pa;
  for (const auto& d : m) {
    pb.push_back(kb[static_cast<size_t>(d.queryIdx)].pt);
    pa.push_back(ka[static_cast<size_t>(d.trainIdx)].pt);
  }
  cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  cv::Mat mask;
  cv::Mat E = cv::findEssentialMat(pb, pa, K, cv::USAC_MAGSAC, 0.999, 1.0, mask);
  cv::Mat R, t;
  int good = cv::recoverPose(E, pb, pa, K, R, t, mask);
  ASSERT_GT(good, 50);
  Eigen::Matrix3d Re;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) Re(i, j) = R.at<double>(i, j);
  Eigen::Quaterniond qref(Re);
  double deg = v.pose.rotation.angularDistance(qref) * 180 / M_PI;
  Eigen::Vector3d tref(t.at<double>(0), t.at<double>(1), t.at<double>(2));
  double tdeg = std::acos(std::clamp(v.pose.translation.normalized().dot(tref.normalized()), -1.0, 1.0)) * 180 / M_PI;
  EXPECT_LT(deg, 2.0) << "rotation differs from the reference by " << deg << " degrees";
  EXPECT_LT(tdeg, 10.0) << "translation direction differs by " << tdeg << " degrees";
  // The pair is a real viewpoint change: a rotation of several degrees.
  EXPECT_GT(v.pose.rotation.angularDistance(Eigen::Quaterniond::Identity()) * 180 / M_PI, 2.0);
  RecordProperty("inliers", static_cast<int>(v.inliers));
}

TEST(Localiser, GrafHomographyAgreesWithGroundTruth) {
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  cv::Mat a = gray(need(kOpencvData + "graf1.png", "opencv-doc"));
  cv::Mat b = gray(need(kOpencvData + "graf3.png", "opencv-doc"));
  cv::FileStorage fs(need(kOpencvData + "H1to3p.xml", "opencv-doc"), cv::FileStorage::READ);
  cv::Mat H;
  fs["H13"] >> H;
  ASSERT_EQ(H.rows, 3);
  LocaliserParams p;
  // No calibration: geometry that needs none.
  View va = view_of(a, Intrinsics{}, p), vb = view_of(b, Intrinsics{}, p);
  Verification v = verify(va, vb, p);  // graf1 pixels to graf3 pixels, as H1to3p
  ASSERT_EQ(v.geometry, Geometry::homography) << "inliers " << v.inliers << " matches " << v.matches;
  EXPECT_GE(v.inliers, p.min_inliers);
  double worst = 0;
  for (double x = 100; x <= 700; x += 100)
    for (double y = 100; y <= 540; y += 110) {
      Eigen::Vector3d e = v.homography * Eigen::Vector3d(x, y, 1);
      cv::Mat g = H * (cv::Mat_<double>(3, 1) << x, y, 1);
      double dx = e.x() / e.z() - g.at<double>(0) / g.at<double>(2);
      double dy = e.y() / e.z() - g.at<double>(1) / g.at<double>(2);
      worst = std::max(worst, std::hypot(dx, dy));
    }
  EXPECT_LT(worst, 5.0) << "pixels off the ground-truth homography (inliers " << v.inliers << ")";
}

std::vector<cv::Mat> cube_frames() {
  std::vector<cv::Mat> out;
  for (int i = 0; i < 80; ++i) out.push_back(gray(need(fmt::format("{}image.{:04}.pgm", kCube, i), "visp-images-data")));
  return out;
}

TEST(Localiser, CubeSequenceMapOnePartLocaliseTheOther) {
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  auto frames = cube_frames();
  Localiser loc(vocab, FeatureParams{}, LocaliserParams{});
  // Map the even frames by EBN, then localise the odd ones: each sits between two mapped views.
  ExperienceOptions eo;
  eo.agent = "cube";
  Foray mapping(loc, eo);
  Intrinsics k = Intrinsics::guess(frames[0].cols, frames[0].rows);
  for (size_t i = 0; i < frames.size(); i += 2) {
    ForayFrame f;
    f.view = loc.make_view(frames[i], k, nullptr, nullptr);
    f.name = std::to_string(i);
    mapping.step(std::move(f));
  }
  PatchInput patch = mapping.patch();
  ASSERT_GT(patch.inserts.size(), 0u);
  EXPECT_LT(patch.inserts.size(), 40u) << "EBN added a node for every frame: nothing localised against its own map";
  for (const auto& ins : patch.inserts) {
    Node n = ins.node;
    ASSERT_TRUE(canonicalize(n).ok());
    loc.add(n);
  }
  size_t ok = 0;
  for (size_t i = 1; i < frames.size(); i += 2) ok += loc.localise(loc.make_view(frames[i], k, nullptr, nullptr)).ok;
  EXPECT_GE(ok, 36u) << "of 40 held-out frames localised against " << patch.inserts.size() << " nodes";
  RecordProperty("nodes", static_cast<int>(patch.inserts.size()));
  RecordProperty("localised", static_cast<int>(ok));

  // A place never seen: the pedestrians of vtest.avi must not localise against the cube.
  auto src = open_frames(need(kOpencvData + "vtest.avi", "opencv-doc"));
  ASSERT_TRUE(src.ok()) << src.status().message();
  cv::Mat g;
  std::string name;
  size_t seen = 0, wrong = 0;
  for (size_t i = 0; i < 795; ++i) {
    auto more = (*src)->next(&g, &name);
    ASSERT_TRUE(more.ok());
    if (!*more) break;
    if (i % 5) continue;
    ++seen;
    wrong += loc.localise(loc.make_view(g, Intrinsics::guess(g.cols, g.rows), nullptr, nullptr)).ok;
  }
  EXPECT_GE(seen, 150u);
  EXPECT_EQ(wrong, 0u) << "frames of vtest.avi localised against the cube";
}

TEST(Localiser, VerdictIsTheSameWhicheverSideAsks) {
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  auto frames = cube_frames();
  Intrinsics k = Intrinsics::guess(frames[0].cols, frames[0].rows);
  auto node_of = [&](const cv::Mat& img, uint8_t tag) {
    Node n;
    n.id.bytes.fill(tag);
    Features f = extract(img, FeatureParams{});
    n.descriptors = to_descriptors(f);
    n.keypoints = f.keypoints;
    set_node_intrinsics(n, k);
    return n;
  };
  std::vector<Node> a{node_of(frames[10], 1)}, b{node_of(frames[12], 2)};
  auto m = make_localiser_matcher(vocab);
  auto ab = m->match(a, b, nullptr);
  auto ba = m->match(b, a, nullptr);
  ASSERT_TRUE(ab.ok() && ba.ok());
  ASSERT_EQ(ab->size(), 1u);
  ASSERT_EQ(ba->size(), 1u);
  EXPECT_EQ((*ab)[0].inliers, (*ba)[0].inliers);
  EXPECT_EQ((*ab)[0].score, (*ba)[0].score);
  EXPECT_TRUE((*ab)[0].pose == (*ba)[0].pose);
}

TEST(Localiser, ProductNeighbourhoodBoundsTheMatchersPairs) {
  using L = std::optional<std::string>;
  EXPECT_TRUE(within_products(L("BROAD/04"), L("BROAD/04"), 1));
  EXPECT_TRUE(within_products(L("BROAD/04"), L("BROAD/05"), 1));
  EXPECT_TRUE(within_products(L("BROAD/05"), L("BROAD/04"), 1));
  EXPECT_FALSE(within_products(L("BROAD/04"), L("BROAD/06"), 1));
  EXPECT_TRUE(within_products(L("BROAD/04"), L("BROAD/06"), 2));
  EXPECT_TRUE(within_products(L("BROAD/04"), L("BROAD/04x"), 0));  // not a block number
  EXPECT_FALSE(within_products(L("BROAD/04"), L("ORI/04"), 1));     // another street
  EXPECT_TRUE(within_products(L("BROAD/04"), L("ORI/04"), -1));     // no bound
  EXPECT_TRUE(within_products(L("BROAD/04"), std::nullopt, 1));    // unlabelled: verified
  EXPECT_TRUE(within_products(L("cam-1"), L("BROAD/09"), 1));      // not a street block
  EXPECT_TRUE(within_products(L("BROAD/"), L("BROAD/09"), 1));
  EXPECT_TRUE(within_products(L("/09"), L("BROAD/09"), 1));

  // The matcher leaves pairs outside the neighbourhood unverified, whatever they show: the
  // same frame twice, labelled on two streets, is no pair; on one block, it is.
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  auto frames = cube_frames();
  Intrinsics k = Intrinsics::guess(frames[0].cols, frames[0].rows);
  auto node_of = [&](const cv::Mat& img, uint8_t tag, const char* product) {
    Node n;
    n.id.bytes.fill(tag);
    Features f = extract(img, FeatureParams{});
    n.descriptors = to_descriptors(f);
    n.keypoints = f.keypoints;
    n.product = product;
    set_node_intrinsics(n, k);
    return n;
  };
  auto m = make_localiser_matcher(vocab);
  MatcherStats st;
  std::vector<Node> a{node_of(frames[10], 1, "BROAD/04")}, far{node_of(frames[12], 2, "ORI/04")},
      near{node_of(frames[12], 3, "BROAD/05")};
  auto none = m->match(a, far, &st);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
  EXPECT_EQ(st.candidates, 0u);
  auto one = m->match(a, near, &st);
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->size(), 1u);
}

}  // namespace
}  // namespace xmap::vision

namespace xmap::vision {
namespace {

// Frame i of a planned foray as EBN takes it: rendered with depth, the planned (noisy)
// odometry, its product, and its ground truth in the quality figures.
ForayFrame foray_frame(const Localiser& loc, const world::Renderer& r, const world::Foray& plan, size_t i,
                       const Intrinsics& k) {
  cv::Mat depth;
  cv::Mat g = r.render(plan, i, &depth);
  ForayFrame fr;
  fr.view = loc.make_view(g, k, &depth, nullptr);
  fr.name = std::to_string(i);
  if (i) fr.odometry = plan.frames[i].odometry;
  fr.product = plan.frames[i].product;
  fr.time = double(i);
  set_truth(fr.quality, plan.frames[i].world_from_camera);
  return fr;
}

// The street world repeats facade textures along a street, so a frame can look like a place a
// few metres on. EBN's odometry gate must refuse those: the bench's ST-ANNES run (forays 1-5 of
// bench_localise) had two false localisations in its fifth foray without it.
TEST(Localiser, OdometryGateRefusesLookAlikePlacesDownTheStreet) {
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  auto made = world::World::make({});
  ASSERT_TRUE(made.ok()) << made.status().message();
  world::World w = std::move(made).value();
  world::Renderer r(w);
  Intrinsics k;
  k.fx = r.camera().fx;
  k.fy = r.camera().fy;
  k.cx = r.camera().cx;
  k.cy = r.camera().cy;
  k.calibrated = true;
  Localiser map(vocab, FeatureParams{}, LocaliserParams{});
  std::map<Uuid, Pose> truth;
  const char* conditions[] = {"day", "dusk", "night", "rain", "fog"};
  size_t judged = 0, wrong = 0;
  for (size_t f = 0; f < 5; ++f) {
    world::ForayOptions o;
    o.street = "ST-ANNES";
    o.condition = conditions[f];
    o.seed = 100 + f;
    auto plan = world::plan_foray(w, o);
    ASSERT_TRUE(plan.ok());
    ExperienceOptions eo;
    eo.agent = "robot";
    eo.seed = 1000 + f;
    Foray foray(map, eo);
    for (size_t i = 0; i < plan->frames.size(); ++i) {
      const Pose& t = plan->frames[i].world_from_camera;
      FrameOutcome out = foray.step(foray_frame(map, r, *plan, i, k));
      if (out.added) truth[out.node] = t;
      if (!out.localisation.ok) continue;
      auto nt = truth.find(out.localisation.node);
      ASSERT_NE(nt, truth.end());
      ++judged;
      Pose est = compose(nt->second, out.localisation.pose);
      wrong += (est.translation - t.translation).norm() > 2.0 ||
               est.rotation.angularDistance(t.rotation) * 180 / M_PI > 10.0;
    }
    for (auto& ins : foray.patch().inserts) {
      Node n = ins.node;
      ASSERT_TRUE(canonicalize(n).ok());
      map.add(n);
    }
  }
  EXPECT_GT(judged, 400u);
  EXPECT_EQ(wrong, 0u) << "false localisations of " << judged;
}

// The street world (default options), for rendering forays.
std::optional<world::World> street_world() {
  auto made = world::World::make({});
  EXPECT_TRUE(made.ok()) << made.status().message();
  if (!made.ok()) return std::nullopt;
  return std::move(made).value();
}

// The calibrated intrinsics of a renderer's camera.
Intrinsics intrinsics_of(const world::Renderer& r) {
  Intrinsics k;
  k.fx = r.camera().fx, k.fy = r.camera().fy, k.cx = r.camera().cx, k.cy = r.camera().cy;
  k.calibrated = true;
  return k;
}

// Frames of one street-world foray, as nodes a robot would record (metric: depth gives points).
struct StreetNodes {
  std::vector<Node> nodes;
  std::vector<View> views;
  std::vector<double> along;  // metres from the street's start
};
StreetNodes street_nodes(const char* street, const char* condition, size_t frames, double spacing) {
  StreetNodes out;
  std::optional<world::World> w = street_world();
  if (!w) return out;
  world::Renderer r(*w);
  Intrinsics k = intrinsics_of(r);
  Localiser loc(vocabulary(), FeatureParams{}, LocaliserParams{});
  world::ForayOptions o;
  o.street = street, o.condition = condition, o.frames = frames, o.spacing = spacing, o.seed = 7;
  auto plan = world::plan_foray(*w, o);
  EXPECT_TRUE(plan.ok());
  if (!plan.ok()) return out;
  for (size_t i = 0; i < plan->frames.size(); ++i) {
    cv::Mat depth;
    cv::Mat g = r.render(*plan, i, &depth);
    View v = loc.make_view(g, k, &depth, nullptr);
    Node n;
    n.id.bytes.fill(uint8_t(i + 1));
    n.descriptors = to_descriptors(v.features);
    n.keypoints = v.features.keypoints;
    for (uint32_t j = 0; j < v.points.size(); ++j)
      if (std::isfinite(v.points[j].z()) && v.points[j].z() > 0) n.landmarks.push_back({j, v.points[j]});
    set_node_intrinsics(n, k);
    out.nodes.push_back(std::move(n));
    out.views.push_back(std::move(v));
    out.along.push_back(plan->frames[i].along);
  }
  return out;
}

// Γ_M's pairs are one place: the verified pose of two nodes further apart than same_place is
// refused even though the localiser would accept it (up to max_offset), since superseding one
// of them would leave a gap in the map.
TEST(Localiser, MatcherPairsOnlyNodesWithinTheSamePlace) {
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  const LocaliserParams p;
  ASSERT_LT(p.same_place, p.max_offset);
  StreetNodes s = street_nodes("ST-ANNES", "day", 24, 1.0);
  ASSERT_EQ(s.nodes.size(), 24u);
  auto m = make_localiser_matcher(vocab);
  size_t near_pairs = 0, far_verified = 0;
  for (size_t i = 0; i + 6 < s.nodes.size(); i += 3) {
    for (size_t j : {i + 1, i + 6}) {
      // verify() with the greater id as the query, as the matcher does.
      Verification v = verify(s.views[j], s.views[i], p);
      std::vector<Node> a{s.nodes[i]}, b{s.nodes[j]};
      auto pairs = m->match(a, b, nullptr);
      ASSERT_TRUE(pairs.ok());
      const bool accepted = v.inliers >= p.min_inliers && v.metric;
      if (!accepted) continue;
      const double apart = v.pose.translation.norm();
      SCOPED_TRACE(testing::Message() << "frames " << i << " and " << j << ", " << apart << " m apart by the pose");
      if (apart <= p.same_place) {
        EXPECT_EQ(pairs->size(), 1u);
        near_pairs += j == i + 1;
      } else {
        EXPECT_TRUE(pairs->empty());
        far_verified += j == i + 6;
      }
    }
  }
  // The street gives both cases: neighbouring frames pair, and frames 6 m apart verify but
  // are refused.
  EXPECT_GE(near_pairs, 3u);
  EXPECT_GE(far_verified, 1u);
}

// A node EBN records keeps the frame's best appearance score against the map it failed to
// localise in, γ under the appearance policy: 0 in an empty map, above 0 once it has nodes.
TEST(Localiser, EbnRecordsTheAppearanceScoreOfANewExperience) {
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  StreetNodes day = street_nodes("ST-ANNES", "day", 12, 2.0), night = street_nodes("ST-ANNES", "night", 12, 2.0);
  ASSERT_EQ(day.views.size(), 12u);
  ASSERT_EQ(night.views.size(), 12u);
  Localiser map(vocab, FeatureParams{}, LocaliserParams{});
  auto drive = [&](const StreetNodes& s, uint64_t seed) {
    ExperienceOptions eo;
    eo.agent = "robot";
    eo.seed = seed;
    Foray f(map, eo);
    for (size_t i = 0; i < s.views.size(); ++i) {
      ForayFrame fr;
      fr.view = s.views[i];
      fr.name = std::to_string(i);
      fr.time = double(i);
      FrameOutcome out = f.step(std::move(fr));
      if (out.added) {
        EXPECT_FLOAT_EQ(float(f.patch().inserts.back().node.quality.at("appearance")), out.localisation.best_score);
      }
    }
    return f.patch();
  };
  PatchInput first = drive(day, 1);
  ASSERT_FALSE(first.inserts.empty());
  for (const auto& ins : first.inserts) EXPECT_EQ(ins.node.quality.at("appearance"), 0.0);
  for (const auto& ins : first.inserts) {
    Node n = ins.node;
    ASSERT_TRUE(canonicalize(n).ok());
    map.add(n);
  }
  PatchInput second = drive(night, 2);  // at night the day map localises little
  ASSERT_FALSE(second.inserts.empty());
  for (const auto& ins : second.inserts) {
    EXPECT_GT(ins.node.quality.at("appearance"), 0.0);
    EXPECT_LE(ins.node.quality.at("appearance"), 1.0);
  }
}

// γ under the inliers policy is the quality of egomotion estimation at a node: the inliers of
// the visual odometry between its frame and the one before (the one after, for a foray's first
// frame), measured even where odometry is given. It was the node's count of features with a 3D
// point, which the feature cap makes about the same for every frame, and a little higher for
// noisy dusk frames (bench_localise's merge: 1000 at dusk against 969-998 by day).
TEST(Localiser, EbnRecordsTheVisualOdometryInliersOfANewExperience) {
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  std::optional<world::World> w = street_world();
  ASSERT_TRUE(w);
  world::Renderer r(*w);
  Intrinsics k = intrinsics_of(r);
  world::ForayOptions o;
  o.street = "ST-ANNES", o.condition = "dusk", o.frames = 40, o.seed = 12;
  auto plan = world::plan_foray(*w, o);
  ASSERT_TRUE(plan.ok());
  Localiser none(vocab, FeatureParams{}, LocaliserParams{});
  ExperienceOptions eo;
  eo.agent = "robot";
  eo.seed = 3;
  Foray foray(none, eo);
  std::vector<View> views;
  std::vector<size_t> added_at;
  for (size_t i = 0; i < plan->frames.size(); ++i) {
    ForayFrame f = foray_frame(none, r, *plan, i, k);
    views.push_back(f.view);
    if (foray.step(std::move(f)).added) added_at.push_back(i);
  }
  PatchInput p = foray.patch();
  ASSERT_EQ(p.inserts.size(), added_at.size());
  ASSERT_GE(added_at.size(), 3u);
  ASSERT_EQ(added_at[0], 0u);
  for (size_t j = 0; j < added_at.size(); ++j) {
    const size_t i = added_at[j];
    Verification v = i ? verify(views[i], views[i - 1], none.params()) : verify(views[1], views[0], none.params());
    const Node& n = p.inserts[j].node;
    SCOPED_TRACE(testing::Message() << "node at frame " << i);
    EXPECT_GT(v.inliers, 0u);
    EXPECT_EQ(n.quality.at("vo_inliers"), double(v.inliers));
    EXPECT_NE(n.quality.at("vo_inliers"), double(n.landmarks.size()));
  }
  // A foray of one frame has no egomotion to measure.
  Foray single(none, eo);
  ForayFrame f = foray_frame(none, r, *plan, 0, k);
  ASSERT_TRUE(single.step(std::move(f)).added);
  EXPECT_EQ(single.patch().inserts.at(0).node.quality.at("vo_inliers"), 0.0);
}

// A robot's map of one foray by EBN from nothing (bench_localise's merge section): the new
// nodes, canonical, with their ground truth.
std::vector<Node> robot_map(const char* street, const char* condition, uint64_t plan_seed, uint64_t seed,
                            const char* agent, ExperienceOptions eo = {}) {
  std::vector<Node> out;
  std::optional<world::World> w = street_world();
  if (!w) return out;
  world::Renderer r(*w);
  Intrinsics k = intrinsics_of(r);
  world::ForayOptions o;
  o.street = street, o.condition = condition, o.seed = plan_seed;
  auto plan = world::plan_foray(*w, o);
  EXPECT_TRUE(plan.ok());
  if (!plan.ok()) return out;
  Localiser none(vocabulary(), FeatureParams{}, LocaliserParams{});
  eo.agent = agent;
  eo.seed = seed;
  Foray foray(none, eo);
  for (size_t i = 0; i < plan->frames.size(); ++i) foray.step(foray_frame(none, r, *plan, i, k));
  for (auto& ins : foray.patch().inserts) {
    Node n = ins.node;
    EXPECT_TRUE(canonicalize(n).ok());
    out.push_back(std::move(n));
  }
  return out;
}

// Metres between a relative pose and the one ground truth gives.
double truth_error(const Node& from, const Node& to, const Pose& to_in_from) {
  Pose t = compose(inverse(*truth_of(from.quality)), *truth_of(to.quality));
  return (to_in_from.translation - t.translation).norm();
}

// The edges between a map's own nodes that are more than 1 m off ground truth.
size_t bad_edges(const std::vector<Node>& nodes) {
  std::map<Uuid, const Node*> by_id;
  for (const Node& n : nodes) by_id[n.id] = &n;
  size_t bad = 0;
  for (const Node& n : nodes)
    for (const Edge& e : n.edges)
      if (auto it = by_id.find(e.to); it != by_id.end()) bad += truth_error(n, *it->second, e.pose) > 1.0;
  return bad;
}

// A robot driving a new street follows its own new experiences, and a look-alike of the last
// one (the same window grid 9 m on, seen from 2 m) once put it 9 m behind where it was: the
// next new node's edge was 9 m wrong, and the robot's own map then refused the true places
// along it (bench_localise: driving the next foray against that map localised 74.6% of its
// frames). Gated by odometry like a localisation against the map, no edge is off.
TEST(Localiser, EbnGatesTheRobotFollowingItsOwnNewExperiences) {
  ASSERT_TRUE(vocabulary());
  std::vector<Node> gated = robot_map("ST-ANNES", "day", 11, 21, "robot-a");
  ExperienceOptions ungated;
  ungated.gate_reach = -1;  // no gate at all
  std::vector<Node> before = robot_map("ST-ANNES", "day", 11, 21, "robot-a", ungated);
  ASSERT_GT(gated.size(), 10u);
  EXPECT_EQ(bad_edges(gated), 0u);
  EXPECT_GE(bad_edges(before), 1u) << "the foray no longer meets the look-alike this test is about";
}

// Γ_M has no odometry between two robots, and a look-alike facade verifies by PnP with a
// pose in the same place: 32 inliers of 81 ratio-test matches, for nodes 9.8 m apart, in
// these two forays. Pairs need pair_inlier_ratio of their matches to be inliers.
TEST(Localiser, MatcherRefusesLookAlikePairs) {
  auto vocab = vocabulary();
  ASSERT_TRUE(vocab);
  std::vector<Node> a = robot_map("ST-ANNES", "day", 11, 21, "robot-a");
  std::vector<Node> b = robot_map("ST-ANNES", "dusk", 12, 22, "robot-b");
  ASSERT_GT(a.size(), 10u);
  ASSERT_GT(b.size(), 10u);
  auto off = [&](const MatchPair& m) {
    const Node &x = a[m.a], &y = b[m.b];
    return x.id < y.id ? truth_error(x, y, m.pose) : truth_error(y, x, m.pose);
  };
  LocaliserParams any_ratio;
  any_ratio.pair_inlier_ratio = 0;
  auto loose = make_localiser_matcher(vocab, any_ratio)->match(a, b, nullptr);
  auto strict = make_localiser_matcher(vocab)->match(a, b, nullptr);
  ASSERT_TRUE(loose.ok());
  ASSERT_TRUE(strict.ok());
  size_t false_loose = 0;
  for (const MatchPair& m : *loose) false_loose += off(m) > 2.0;
  EXPECT_GE(false_loose, 1u) << "the forays no longer meet the look-alike this test is about";
  ASSERT_GE(strict->size(), 10u);
  for (const MatchPair& m : *strict) EXPECT_LE(off(m), 2.0) << "pair " << m.a << " " << m.b;
}

}  // namespace
}  // namespace xmap::vision
