// The street world: its catalogue, determinism, exact depth, homography-consistent frames,
// sensor noise statistics, conditions, save/load and the foray files. The photographs come
// from Debian's opencv-doc (installed by scripts/install-deps.sh); without them these tests
// fail, naming the package.
#include <gtest/gtest.h>

#include <stdlib.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>

#include <Eigen/Geometry>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgcodecs.hpp>

#include "xmap/world/world.h"

namespace xmap::world {
namespace {

namespace fs = std::filesystem;

std::vector<StreetSpec> small_catalogue() { return {{"ALPHA", 6, 60}, {"BETA", 5, 50}, {"GAMMA", 4, 40}}; }

MakeOptions small_options(uint64_t seed = 7) {
  MakeOptions o;
  o.seed = seed;
  o.catalogue = small_catalogue();
  o.pixels_per_metre = 30;
  return o;
}

// One world for the suite: making it cuts ~100 textures from the photographs.
const World& small_world() {
  static const Result<World> w = World::make(small_options());
  if (!w.ok()) ADD_FAILURE() << "World::make failed: " << w.status().message();
  return w.value();
}

struct TempDir {
  fs::path path;
  TempDir() {
    std::string t = (fs::temp_directory_path() / "xmap-world-test-XXXXXX").string();
    path = ::mkdtemp(t.data());
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

Foray foray(const World& w, const std::string& street, const std::string& cond, uint64_t seed = 1,
            size_t frames = 0, bool reverse = false) {
  ForayOptions o;
  o.street = street;
  o.condition = cond;
  o.seed = seed;
  o.frames = frames;
  o.reverse = reverse;
  auto f = plan_foray(w, o);
  EXPECT_TRUE(f.ok()) << f.status().message();
  return f.value();
}

bool same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::countNonZero(a != b) == 0;
}

TEST(WorldCatalogue, TableOneIsThePapers) {
  std::vector<StreetSpec> want = {{"ST-ANNES", 12, 143},   {"BEVINGTON", 15, 180}, {"RHODES", 21, 260},
                                  {"TRINITY", 28, 350},    {"BLACKHALL", 17, 210}, {"OBSERVATORY", 26, 322},
                                  {"ORI", 36, 450},        {"BROAD", 18, 440},     {"MATERIALS", 24, 300}};
  EXPECT_EQ(table_one(), want);
  EXPECT_EQ(MakeOptions{}.catalogue, want);
}

TEST(WorldCatalogue, ParsesAndRejects) {
  auto c = parse_catalogue("# streets\nHIGH 10 120\n\n  LOW 3 45.5\n", "cat.txt");
  ASSERT_TRUE(c.ok()) << c.status().message();
  ASSERT_EQ(c->size(), 2u);
  EXPECT_EQ((*c)[1], (StreetSpec{"LOW", 3, 45.5}));
  for (const char* bad : {"HIGH 10\n", "HIGH x 100\n", "HIGH 0 100\n", "HIGH 3 5\n", "A/B 3 100\n",
                          "HIGH 3 100 extra\n", "HIGH 3 100\nHIGH 4 100\n", "# nothing\n"}) {
    auto r = parse_catalogue(bad, "cat.txt");
    EXPECT_FALSE(r.ok()) << bad;
    if (!r.ok()) {
      EXPECT_NE(r.status().message().find("cat.txt"), std::string::npos);
    }
  }
}

TEST(WorldMake, MissingPhotographsNameThePackage) {
  MakeOptions o = small_options();
  o.photo_dir = "/nonexistent/opencv-doc-data";
  auto w = World::make(o);
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), Code::not_found);
  EXPECT_NE(w.status().message().find("opencv-doc"), std::string::npos) << w.status().message();
}

TEST(WorldMake, NetworkSharesJunctions) {
  const World& w = small_world();
  ASSERT_EQ(w.streets().size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    const Street& s = w.streets()[i];
    EXPECT_EQ(s.name, small_catalogue()[i].name);
    EXPECT_EQ(s.items, small_catalogue()[i].items);
    EXPECT_DOUBLE_EQ((s.end - s.start).norm(), s.length);
    EXPECT_GE(s.width, 12);
    EXPECT_LE(s.width, 16);
  }
  EXPECT_EQ(w.streets()[0].end, w.streets()[1].start);
  EXPECT_EQ(w.streets()[1].neighbours, (std::vector<size_t>{0, 2}));
  EXPECT_EQ(w.adjacent_products("ALPHA/05"), (std::vector<std::string>{"ALPHA/04", "BETA/00"}));
  EXPECT_EQ(w.adjacent_products("BETA/00"), (std::vector<std::string>{"BETA/01", "ALPHA/05"}));
  EXPECT_TRUE(w.adjacent_products("ALPHA/06").empty());
  EXPECT_TRUE(w.adjacent_products("NOPE/00").empty());
  // Facades on both sides, buildings 6 to 25 m (a remainder may join the last), 8 to 14 m high.
  int left = 0, right = 0, vans = 0, posters_changed = 0;
  for (const Surface& s : w.surfaces()) {
    if (s.kind == SurfaceKind::facade) {
      (s.side > 0 ? left : right)++;
      EXPECT_GE(s.width, 6 - 1e-9);
      EXPECT_LE(s.width, 31 + 1e-9);
      EXPECT_GE(s.height, 8);
      EXPECT_LE(s.height, 14);
    }
    vans += s.kind == SurfaceKind::van;
    posters_changed += s.kind == SurfaceKind::poster && s.state == 2;
  }
  EXPECT_GT(left, 3);
  EXPECT_GT(right, 3);
  EXPECT_GT(vans, 0);
  EXPECT_GT(posters_changed, 0);
}

TEST(WorldForay, ProductLabels) {
  const World& w = small_world();
  Foray f = foray(w, "ALPHA", "day");
  ASSERT_GT(f.frames.size(), 50u);
  EXPECT_EQ(f.frames.front().product, "ALPHA/00");
  EXPECT_EQ(f.frames.back().product, "ALPHA/05");
  for (const ForayFrame& fr : f.frames) {
    int want = std::min(5, int(fr.along / 10));
    EXPECT_EQ(fr.product, fmt::format("ALPHA/{:02d}", want));
  }
  Foray r = foray(w, "ALPHA", "day", 1, 0, true);
  EXPECT_EQ(r.frames.front().product, "ALPHA/05");
  EXPECT_EQ(r.frames.back().product, "ALPHA/00");
  EXPECT_EQ(foray(w, "ALPHA", "day", 1, 7).frames.size(), 7u);
  ForayOptions bad;
  bad.street = "OMEGA";
  auto e = plan_foray(w, bad);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("'OMEGA'"), std::string::npos);
  bad.street = "ALPHA";
  bad.condition = "hail";
  e = plan_foray(w, bad);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("'hail'"), std::string::npos);
}

TEST(WorldRender, Deterministic) {
  const World& w = small_world();
  auto again = World::make(small_options());
  ASSERT_TRUE(again.ok()) << again.status().message();
  Renderer r1(w), r2(*again);
  for (const char* c : {"day", "noise", "rain", "night"}) {
    Foray f1 = foray(w, "BETA", c, 3, 12), f2 = foray(*again, "BETA", c, 3, 12);
    EXPECT_TRUE(same(r1.render(f1, 10), r2.render(f2, 10))) << c;
  }
  // Another foray seed moves the camera; another world seed changes the world.
  Foray a = foray(w, "BETA", "day", 3, 12), b = foray(w, "BETA", "day", 4, 12);
  EXPECT_FALSE(same(r1.render(a, 10), r1.render(b, 10)));
  auto other = World::make(small_options(8));
  ASSERT_TRUE(other.ok());
  Renderer r3(*other);
  EXPECT_FALSE(same(r1.render(a, 10), r3.render(foray(*other, "BETA", "day", 3, 12), 10)));
}

TEST(WorldRender, ThreadSafe) {
  const World& w = small_world();
  Renderer r(w);
  Foray f = foray(w, "ALPHA", "sun", 2, 20);
  cv::Mat a, b, want = r.render(f, 15);
  std::thread t1([&] { a = r.render(f, 15); }), t2([&] { b = r.render(f, 15); });
  t1.join();
  t2.join();
  EXPECT_TRUE(same(a, want));
  EXPECT_TRUE(same(b, want));
}

// Back-projects a pixel with its depth into the world.
Eigen::Vector3d back_project(const Camera& c, const Pose& wc, int x, int y, double z) {
  Eigen::Vector3d p((x - c.cx) / c.fx * z, (y - c.cy) / c.fy * z, z);
  return wc.rotation * p + wc.translation;
}

TEST(WorldRender, DepthLiesOnTheSurfaces) {
  const World& w = small_world();
  Renderer r(w);
  Foray f = foray(w, "ALPHA", "day", 5, 30);
  cv::Mat depth;
  r.render(f, 25, &depth);
  ASSERT_EQ(depth.type(), CV_32FC1);
  int checked = 0, on = 0, sky = 0;
  for (int y = 0; y < depth.rows; y += 7)
    for (int x = 0; x < depth.cols; x += 7) {
      float z = depth.at<float>(y, x);
      if (z == 0) {
        ++sky;
        continue;
      }
      ++checked;
      Eigen::Vector3d p = back_project(r.camera(), f.frames[25].world_from_camera, x, y, z);
      double best = 1e9;
      for (const Surface& s : w.surfaces()) {
        if (s.state == 2) continue;
        Eigen::Vector3d q = p - s.origin;
        double a = q.dot(s.u), b = q.dot(s.v);
        if (a < -1e-3 || a > s.width + 1e-3 || b < -1e-3 || b > s.height + 1e-3) continue;
        best = std::min(best, std::abs(q.dot(s.normal())));
      }
      on += best < 1e-3 * std::max(1.0, double(z) / 10);
    }
  EXPECT_GT(checked, 3000);
  EXPECT_GT(sky, 100);  // the sky above the street
  EXPECT_EQ(on, checked);
}

// A pixel of frame A carried by its depth into frame B (ground-truth poses) has B's grey
// value there: the frames are views of the same textured planes.
TEST(WorldRender, PhotometricallyConsistentUnderDay) {
  const World& w = small_world();
  Renderer r(w);
  Foray f = foray(w, "ALPHA", "day", 6, 40);
  const Camera& c = r.camera();
  for (size_t k : {10u, 30u}) {
    cv::Mat da, db;
    cv::Mat a = r.render(f, k, &da), b = r.render(f, k + 1, &db);
    const Pose& pa = f.frames[k].world_from_camera;
    const Pose& pb = f.frames[k + 1].world_from_camera;
    int n = 0, good = 0;
    double sum = 0;
    for (int y = 2; y < a.rows; y += 3)
      for (int x = 2; x < a.cols; x += 3) {
        float z = da.at<float>(y, x);
        if (z < 2 || z > 40) continue;
        Eigen::Vector3d pw = back_project(c, pa, x, y, z);
        Eigen::Vector3d q = pb.rotation.conjugate() * (pw - pb.translation);
        if (q.z() < 1) continue;
        double u = c.fx * q.x() / q.z() + c.cx, v = c.fy * q.y() / q.z() + c.cy;
        int ui = int(std::lround(u)), vi = int(std::lround(v));
        if (ui < 1 || vi < 1 || ui >= a.cols - 1 || vi >= a.rows - 1) continue;
        if (std::abs(db.at<float>(vi, ui) - q.z()) > 0.02 * q.z()) continue;  // occluded in B
        // Bilinear in B at the exact projection.
        int x0 = int(std::floor(u)), y0 = int(std::floor(v));
        double fx = u - x0, fy = v - y0;
        double gb = (1 - fx) * (1 - fy) * b.at<uint8_t>(y0, x0) + fx * (1 - fy) * b.at<uint8_t>(y0, x0 + 1) +
                    (1 - fx) * fy * b.at<uint8_t>(y0 + 1, x0) + fx * fy * b.at<uint8_t>(y0 + 1, x0 + 1);
        double diff = std::abs(gb - a.at<uint8_t>(y, x));
        ++n;
        sum += diff;
        good += diff < 12;
      }
    ASSERT_GT(n, 5000);
    EXPECT_GT(double(good) / n, 0.85) << "frame " << k;
    EXPECT_LT(sum / n, 6.0) << "frame " << k;
  }
}

TEST(WorldForay, OdometryAndGpsNoiseMatchTheSettings) {
  const World& w = small_world();
  ForayOptions o;
  o.street = "ALPHA";
  o.spacing = 0.5;
  std::vector<double> scale_err, yaw_err, gps_err, bias;
  for (uint64_t seed = 1; seed <= 200; ++seed) {
    o.seed = seed;
    auto f = plan_foray(w, o);
    ASSERT_TRUE(f.ok());
    bias.push_back(f->odometry_scale_bias);
    for (size_t k = 1; k < f->frames.size(); ++k) {
      const Pose& a = f->frames[k - 1].world_from_camera;
      const Pose& b = f->frames[k].world_from_camera;
      Eigen::Vector3d t = a.rotation.conjugate() * (b.translation - a.translation);
      Eigen::Quaterniond rel = a.rotation.conjugate() * b.rotation;
      const Pose& odo = f->frames[k].odometry;
      scale_err.push_back(odo.translation.norm() / t.norm() - 1 - f->odometry_scale_bias);
      Eigen::AngleAxisd e(rel.conjugate() * odo.rotation);
      yaw_err.push_back(e.angle() * (e.axis().y() < 0 ? -1 : 1) * 180 / M_PI);
    }
    for (const ForayFrame& fr : f->frames) {
      Eigen::Vector3d t = fr.world_from_camera.translation;
      gps_err.push_back(fr.gps.x() - t.x());
      gps_err.push_back(fr.gps.y() - t.y());
    }
    EXPECT_EQ(f->frames.front().odometry, Pose{});
  }
  auto rms = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x * x;
    return std::sqrt(s / v.size());
  };
  EXPECT_NEAR(rms(scale_err), o.odometry_translation_sigma, 0.1 * o.odometry_translation_sigma);
  EXPECT_NEAR(rms(yaw_err), o.odometry_yaw_sigma, 0.1 * o.odometry_yaw_sigma);
  EXPECT_NEAR(rms(bias), o.odometry_scale_sigma, 0.2 * o.odometry_scale_sigma);
  EXPECT_NEAR(rms(gps_err), o.gps_sigma, 0.25 * o.gps_sigma);
  // Lateral jitter stays near its sigma and inside the street.
  auto f = plan_foray(w, o);
  double lat = 0;
  for (const ForayFrame& fr : f->frames) lat = std::max(lat, std::abs(fr.lateral));
  EXPECT_GT(lat, 0.05);
  EXPECT_LT(lat, w.streets()[0].width / 2 - 1.9);
}

double mean_of(const cv::Mat& m, const cv::Mat& mask = {}) { return cv::mean(m, mask)[0]; }
double stddev_of(const cv::Mat& m, const cv::Mat& mask) {
  cv::Scalar mu, sd;
  cv::meanStdDev(m, mu, sd, mask);
  return sd[0];
}

TEST(WorldRender, ConditionsChangeTheImageAsIntended) {
  const World& w = small_world();
  Renderer r(w);
  cv::Mat depth;
  cv::Mat day = r.render(foray(w, "ALPHA", "day", 9, 20), 15, &depth);
  cv::Mat night = r.render(foray(w, "ALPHA", "night", 9, 20), 15);
  cv::Mat fog = r.render(foray(w, "ALPHA", "fog", 9, 20), 15);
  cv::Mat dusk = r.render(foray(w, "ALPHA", "dusk", 9, 20), 15);
  EXPECT_LT(mean_of(night), 0.5 * mean_of(day));
  EXPECT_LT(mean_of(dusk), 0.8 * mean_of(day));
  cv::Mat far = (depth > 25) & (depth < 200), near = (depth > 0.1) & (depth < 8);
  ASSERT_GT(cv::countNonZero(far), 1000);
  ASSERT_GT(cv::countNonZero(near), 1000);
  EXPECT_LT(stddev_of(fog, far), 0.5 * stddev_of(day, far));
  EXPECT_GT(stddev_of(fog, near), 0.6 * stddev_of(day, near));
  cv::Mat noisy = r.render(foray(w, "ALPHA", "noise", 9, 20), 15), diff;
  cv::absdiff(noisy, day, diff);
  EXPECT_GT(mean_of(diff), 5);
  // Structural change: some frame of the street shows what day does not, and it is the same
  // on another foray (the vans stay put).
  Foray fc = foray(w, "ALPHA", "change", 9), fd = foray(w, "ALPHA", "day", 9);
  double most = 0;
  for (size_t k = 0; k < fc.frames.size(); k += 5) {
    cv::Mat dd;
    cv::absdiff(r.render(fc, k), r.render(fd, k), dd);
    most = std::max(most, double(cv::countNonZero(dd > 40)) / dd.total());
  }
  EXPECT_GT(most, 0.02);
  Pose at = fc.frames[20].world_from_camera;
  Condition change = find_condition("change").value(), day_c = find_condition("day").value();
  change.noise = day_c.noise = 0;
  cv::Mat c1 = r.render(at, change, 1), c2 = r.render(at, change, 2);
  EXPECT_TRUE(same(c1, c2));
}

TEST(WorldSave, RoundTripRendersTheSameFrames) {
  const World& w = small_world();
  TempDir tmp;
  fs::path dir = tmp.path / "world";
  ASSERT_TRUE(w.save(dir).ok());
  EXPECT_EQ(w.save(dir).code(), Code::conflict);
  auto l = World::load(dir);
  ASSERT_TRUE(l.ok()) << l.status().message();
  EXPECT_EQ(l->seed(), w.seed());
  EXPECT_EQ(l->surfaces().size(), w.surfaces().size());
  Renderer r1(w), r2(*l);
  for (const char* c : {"day", "night", "change", "sun"}) {
    Foray f1 = foray(w, "GAMMA", c, 2, 30), f2 = foray(*l, "GAMMA", c, 2, 30);
    cv::Mat d1, d2;
    EXPECT_TRUE(same(r1.render(f1, 20, &d1), r2.render(f2, 20, &d2))) << c;
    EXPECT_TRUE(same(d1, d2)) << c;
  }
  uintmax_t bytes = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) bytes += e.file_size();
  EXPECT_LT(bytes, 10u << 20);
  EXPECT_EQ(World::load(tmp.path / "missing").status().code(), Code::not_found);
  std::ofstream(dir / "world.json") << "{\"format\": 1}";
  EXPECT_EQ(World::load(dir).status().code(), Code::corruption);
}

TEST(WorldForay, WritesTheLocalisersFiles) {
  const World& w = small_world();
  TempDir tmp;
  fs::path out = tmp.path / "foray";
  Foray f = foray(w, "BETA", "dawn", 4, 5);
  size_t calls = 0;
  WriteForayOptions o;
  o.progress = [&](size_t done, size_t total) {
    EXPECT_EQ(total, 5u);
    EXPECT_LE(done, total);
    ++calls;
  };
  ASSERT_TRUE(write_foray(w, f, out, o).ok());
  EXPECT_EQ(calls, 5u);
  for (const char* name : {"calib.yml", "odometry.txt", "truth.txt", "gps.txt", "labels.txt", "foray.json",
                           "frames/000004.png", "depth/000004.png"})
    EXPECT_TRUE(fs::is_regular_file(out / name)) << name;
  EXPECT_FALSE(fs::exists(out / "frames/000005.png"));
  Renderer r(w);
  cv::Mat depth, img = r.render(f, 3, &depth);
  EXPECT_TRUE(same(cv::imread((out / "frames/000003.png").string(), cv::IMREAD_UNCHANGED), img));
  cv::Mat mm = cv::imread((out / "depth/000003.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(mm.type(), CV_16UC1);
  for (int y = 0; y < mm.rows; y += 11)
    for (int x = 0; x < mm.cols; x += 11) {
      float z = depth.at<float>(y, x);
      if (z > 0 && z < 65) {
        EXPECT_NEAR(mm.at<uint16_t>(y, x), z * 1000, 0.51);
      }
      if (z == 0) {
        EXPECT_EQ(mm.at<uint16_t>(y, x), 0);
      }
    }
  cv::FileStorage fsr((out / "calib.yml").string(), cv::FileStorage::READ);
  cv::Mat K;
  fsr["camera_matrix"] >> K;
  EXPECT_EQ(K.type(), CV_64F);
  EXPECT_EQ(K.at<double>(0, 0), 500);
  EXPECT_EQ(K.at<double>(1, 2), 239.5);
  EXPECT_EQ(int(fsr["image_width"]), 640);
  std::ifstream odo(out / "odometry.txt");
  std::string line;
  std::getline(odo, line);
  EXPECT_EQ(line[0], '#');
  std::getline(odo, line);
  EXPECT_EQ(line, "000000.png 0 0 0 0 0 0 1");
  std::ifstream labels(out / "labels.txt");
  std::getline(labels, line);
  std::getline(labels, line);
  EXPECT_EQ(line, "000000.png BETA/00");
  // An existing directory is refused and left alone; a missing parent too.
  EXPECT_EQ(write_foray(w, f, out).code(), Code::conflict);
  EXPECT_EQ(write_foray(w, f, tmp.path / "no" / "such").code(), Code::invalid);
  size_t entries = 0;
  for (const auto& e : fs::directory_iterator(tmp.path)) entries += !e.path().empty();
  EXPECT_EQ(entries, 1u);  // no temporary left behind
}

}  // namespace
}  // namespace xmap::world
