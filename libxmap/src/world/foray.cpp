// Conditions, forays (planned drives with ground truth and noisy sensors) and their files.
#include <fstream>
#include <atomic>
#include <mutex>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgcodecs.hpp>

#include "internal.h"

namespace xmap::world {

namespace fs = std::filesystem;
using detail::Rng;

const std::vector<Condition>& conditions() {
  static const std::vector<Condition> all = [] {
    std::vector<Condition> v;
    Condition day;
    day.name = "day";
    day.description = "clear daylight, neutral white balance";
    v.push_back(day);
    Condition c = day;
    c.name = "dawn";
    c.description = "low warm light: darker, higher gamma, 3200 K";
    c.gain = 0.7, c.gamma = 1.25, c.contrast = 0.85, c.temperature = 3200, c.sky = 175, c.noise = 2.5;
    v.push_back(c);
    c = day;
    c.name = "dusk";
    c.description = "blue hour: dark, cool 9000 K, noisier";
    c.gain = 0.5, c.gamma = 1.3, c.contrast = 0.8, c.temperature = 9000, c.sky = 125, c.noise = 3;
    v.push_back(c);
    c = day;
    c.name = "overcast";
    c.description = "flat grey light: low contrast, bright sky";
    c.gain = 0.9, c.gamma = 0.9, c.contrast = 0.7, c.temperature = 7000, c.sky = 240, c.noise = 1.5;
    v.push_back(c);
    c = day;
    c.name = "sun";
    c.description = "low sun, hard shadows cast by the facades onto the road and each other";
    c.gain = 1.1, c.contrast = 1.1, c.temperature = 5500, c.sky = 225, c.shadows = true, c.sun_elevation = 35;
    v.push_back(c);
    c = day;
    c.name = "fog";
    c.description = "contrast falls with depth (1/e at 30 m) towards a grey veil";
    c.fog_distance = 30, c.fog_level = 195, c.sky = 195, c.noise = 1.5;
    v.push_back(c);
    c = day;
    c.name = "rain";
    c.description = "darker, blurred, light haze and rain streaks";
    c.gain = 0.72, c.contrast = 0.8, c.blur = 1.3, c.streaks = 250, c.sky = 150, c.noise = 2,
    c.fog_distance = 120, c.fog_level = 150;
    v.push_back(c);
    c = day;
    c.name = "noise";
    c.description = "daylight through a noisy sensor (sigma 10 grey levels)";
    c.noise = 10;
    v.push_back(c);
    c = day;
    c.name = "night";
    c.description = "dark: street lights fall off with distance, some windows lit, high noise";
    c.night = true, c.gamma = 1.1, c.sky = 12, c.noise = 5, c.temperature = 4000;
    v.push_back(c);
    c = day;
    c.name = "change";
    c.description = "daylight after structural change: parked vans, scaffolding, swapped posters";
    c.change = true;
    v.push_back(c);
    return v;
  }();
  return all;
}

Result<Condition> find_condition(std::string_view name) {
  std::string known;
  for (const Condition& c : conditions()) {
    if (c.name == name) return c;
    known += (known.empty() ? "" : ", ") + c.name;
  }
  return Error(Code::invalid, "unknown condition '{}' (known: {})", name, known);
}

namespace {

bool finite_nonneg(double v) { return std::isfinite(v) && v >= 0; }

Pose camera_pose(const Eigen::Vector2d& xy, double yaw) {
  Eigen::Vector3d fwd(std::cos(yaw), std::sin(yaw), 0), right(std::sin(yaw), -std::cos(yaw), 0),
      down(0, 0, -1);
  Eigen::Matrix3d R;
  R.col(0) = right;
  R.col(1) = down;
  R.col(2) = fwd;
  Pose p;
  p.rotation = Eigen::Quaterniond(R).normalized();
  p.translation = Eigen::Vector3d(xy.x(), xy.y(), kCameraHeight);
  return p;
}

// An AR(1) process with correlation length `corr` metres, sampled every `step` metres.
struct Smooth {
  double value = 0;
  void step(Rng& r, double sigma, double corr, double step) {
    double c = std::exp(-step / corr);
    value = c * value + std::sqrt(1 - c * c) * sigma * r.normal();
  }
};

}  // namespace

Result<Foray> plan_foray(const World& world, const ForayOptions& o) {
  auto si = world.find_street(o.street);
  if (!si) {
    std::string known;
    for (const Street& s : world.streets()) known += (known.empty() ? "" : ", ") + s.name;
    return Error(Code::invalid, "unknown street '{}' (known: {})", o.street, known);
  }
  XMAP_ASSIGN(Condition cond, find_condition(o.condition));
  if (!(std::isfinite(o.spacing) && o.spacing > 0.01 && o.spacing <= 100))
    return Error(Code::invalid, "spacing {} not in (0.01, 100] metres", o.spacing);
  if (!finite_nonneg(o.lateral_sigma) || !finite_nonneg(o.heading_sigma) || !finite_nonneg(o.gps_sigma) ||
      !finite_nonneg(o.odometry_scale_sigma) || !finite_nonneg(o.odometry_translation_sigma) ||
      !finite_nonneg(o.odometry_yaw_sigma) || !(finite_nonneg(o.speed_jitter) && o.speed_jitter < 0.9))
    return Error(Code::invalid, "noise settings must be finite and not negative (speed jitter < 0.9)");
  const Street& st = world.streets()[*si];
  Foray f;
  f.options = o;
  f.world_seed = world.seed();
  f.condition = cond;
  f.street = *si;
  Rng r(detail::mix(detail::mix(world.seed(), detail::hash_string(st.name)), detail::mix(o.seed, 0x666f726179ULL)));

  // The path in the travel frame: distance travelled, offset to the left of travel, jitter.
  std::vector<double> s_t, lat_t, head_t;
  Smooth lat, speed, head;
  lat.value = o.lateral_sigma * r.normal();
  head.value = o.heading_sigma * r.normal();
  // Stay clear of the kerb: the camera rides on a car, not a pavement.
  const double max_lat = std::max(0.0, st.width / 2 - 2.0);
  for (double s = 0; s <= st.length + 1e-9 && (o.frames == 0 || s_t.size() < o.frames);) {
    s_t.push_back(s);
    lat_t.push_back(std::clamp(lat.value, -max_lat, max_lat));
    head_t.push_back(head.value * M_PI / 180);
    double step = o.spacing * (1 + std::clamp(speed.value, -0.8, 0.8));
    speed.step(r, o.speed_jitter, 20, step);
    lat.step(r, o.lateral_sigma, 15, step);
    head.step(r, o.heading_sigma, 10, step);
    s += step;
  }
  const size_t n = s_t.size();
  const Eigen::Vector2d d = o.reverse ? Eigen::Vector2d(-st.direction()) : st.direction();
  const double base_yaw = std::atan2(d.y(), d.x());
  f.odometry_scale_bias = o.odometry_scale_sigma * r.normal();
  Eigen::Vector2d gps_err(o.gps_sigma * r.normal(), o.gps_sigma * r.normal());
  for (size_t k = 0; k < n; ++k) {
    ForayFrame fr;
    fr.name = fmt::format("{:06d}.png", k);
    fr.along = o.reverse ? st.length - s_t[k] : s_t[k];
    fr.lateral = o.reverse ? -lat_t[k] : lat_t[k];
    // The path's own heading (central differences) plus the smooth heading jitter.
    size_t k0 = k > 0 ? k - 1 : k, k1 = k + 1 < n ? k + 1 : k;
    double slope = k1 > k0 ? std::atan2(lat_t[k1] - lat_t[k0], s_t[k1] - s_t[k0]) : 0;
    Eigen::Vector2d xy = st.start + fr.along * st.direction() + fr.lateral * st.left();
    fr.world_from_camera = camera_pose(xy, base_yaw + slope + head_t[k]);
    fr.product = st.product_at(fr.along);
    if (k > 0) {
      const Pose& a = f.frames[k - 1].world_from_camera;
      const Pose& b = fr.world_from_camera;
      Eigen::Quaterniond rel = a.rotation.conjugate() * b.rotation;
      Eigen::Vector3d t = a.rotation.conjugate() * (b.translation - a.translation);
      t *= 1 + f.odometry_scale_bias + o.odometry_translation_sigma * r.normal();
      double dyaw = o.odometry_yaw_sigma * M_PI / 180 * r.normal();
      // Camera y points down: a yaw error turns about it.
      rel = (rel * Eigen::Quaterniond(Eigen::AngleAxisd(dyaw, Eigen::Vector3d::UnitY()))).normalized();
      fr.odometry.rotation = rel;
      fr.odometry.translation = t;
      gps_err = 0.9 * gps_err + std::sqrt(1 - 0.81) * o.gps_sigma * Eigen::Vector2d(r.normal(), r.normal());
    }
    fr.gps = xy + gps_err;
    f.frames.push_back(fr);
  }
  return f;
}

namespace {

std::string pose_line(const std::string& name, const Pose& p) {
  const auto& t = p.translation;
  const auto& q = p.rotation;
  return fmt::format("{} {:.9g} {:.9g} {:.9g} {:.9g} {:.9g} {:.9g} {:.9g}\n", name, t.x(), t.y(), t.z(), q.x(),
                     q.y(), q.z(), q.w());
}

Status write_text(const fs::path& p, const std::string& text) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f << text;
  f.close();
  if (!f) return Error(Code::io, "unable to write '{}'", p.string());
  return Status::Ok();
}

Status write_all(const World& world, const Foray& foray, const fs::path& dir, const WriteForayOptions& o) {
  std::error_code ec;
  fs::create_directory(dir / "frames", ec);
  if (!ec && o.depth) fs::create_directory(dir / "depth", ec);
  if (ec) return Error(Code::io, "unable to create directories in '{}': {}", dir.string(), ec.message());
  const size_t n = foray.frames.size();
  Renderer renderer(world, o.camera);
  // Two workers render alternate frames; every frame is independent, so the bytes do not
  // depend on the number of threads.
  std::vector<std::string> errors(n);
  std::atomic<size_t> next{0}, done{0};
  std::mutex progress_mutex;
  auto work = [&] {
    for (size_t k; (k = next.fetch_add(1)) < n;) {
      cv::Mat depth;
      cv::Mat img = renderer.render(foray, k, o.depth ? &depth : nullptr);
      const std::string& name = foray.frames[k].name;
      try {
        if (!cv::imwrite((dir / "frames" / name).string(), img, {cv::IMWRITE_PNG_COMPRESSION, 3}))
          errors[k] = fmt::format("unable to write '{}'", (dir / "frames" / name).string());
        if (o.depth) {
          cv::Mat mm(depth.size(), CV_16U);
          for (int y = 0; y < depth.rows; ++y) {
            const float* z = depth.ptr<float>(y);
            uint16_t* m = mm.ptr<uint16_t>(y);
            for (int x = 0; x < depth.cols; ++x) {
              double v = std::floor(double(z[x]) * 1000.0 + 0.5);
              m[x] = v >= 1 && v <= 65535 ? uint16_t(v) : 0;  // beyond 65.535 m: none
            }
          }
          if (!cv::imwrite((dir / "depth" / name).string(), mm, {cv::IMWRITE_PNG_COMPRESSION, 3}))
            errors[k] = fmt::format("unable to write '{}'", (dir / "depth" / name).string());
        }
      } catch (const cv::Exception& e) {
        errors[k] = fmt::format("unable to write frame '{}': {}", name, e.what());
      }
      size_t c = done.fetch_add(1) + 1;
      if (o.progress) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        o.progress(c, n);
      }
    }
  };
  std::thread helper(work);
  work();
  helper.join();
  for (const std::string& e : errors)
    if (!e.empty()) return Status(Code::io, e);

  const Camera& c = o.camera;
  try {
    cv::FileStorage fsr((dir / "calib.yml").string(), cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!fsr.isOpened()) return Error(Code::io, "unable to write '{}'", (dir / "calib.yml").string());
    fsr << "camera_matrix" << cv::Mat(c.K());
    fsr << "image_width" << c.width;
    fsr << "image_height" << c.height;
    fsr.release();
  } catch (const cv::Exception& e) {
    return Error(Code::io, "unable to write '{}': {}", (dir / "calib.yml").string(), e.what());
  }
  std::string odo = "# NAME tx ty tz qx qy qz qw: this camera in the previous one (p_prev = R p_this + t), noisy\n";
  std::string truth = "# NAME tx ty tz qx qy qz qw: world_from_camera (p_world = R p_cam + t)\n";
  std::string gps = "# NAME x y: metres, noisy\n", labels = "# NAME PRODUCT\n";
  for (const ForayFrame& fr : foray.frames) {
    odo += pose_line(fr.name, fr.odometry);
    truth += pose_line(fr.name, fr.world_from_camera);
    gps += fmt::format("{} {:.3f} {:.3f}\n", fr.name, fr.gps.x(), fr.gps.y());
    labels += fmt::format("{} {}\n", fr.name, fr.product);
  }
  const ForayOptions& fo = foray.options;
  nlohmann::json j = {{"format", "xmap-foray 1"},
                      {"world_seed", foray.world_seed},
                      {"street", fo.street},
                      {"condition", foray.condition.name},
                      {"seed", fo.seed},
                      {"spacing", fo.spacing},
                      {"frames_limit", fo.frames},
                      {"reverse", fo.reverse},
                      {"lateral_sigma", fo.lateral_sigma},
                      {"speed_jitter", fo.speed_jitter},
                      {"heading_sigma", fo.heading_sigma},
                      {"odometry_scale_sigma", fo.odometry_scale_sigma},
                      {"odometry_translation_sigma", fo.odometry_translation_sigma},
                      {"odometry_yaw_sigma", fo.odometry_yaw_sigma},
                      {"odometry_scale_bias", foray.odometry_scale_bias},
                      {"gps_sigma", fo.gps_sigma},
                      {"depth", o.depth},
                      {"frames", n}};
  XMAP_TRY(write_text(dir / "odometry.txt", odo));
  XMAP_TRY(write_text(dir / "truth.txt", truth));
  XMAP_TRY(write_text(dir / "gps.txt", gps));
  XMAP_TRY(write_text(dir / "labels.txt", labels));
  XMAP_TRY(write_text(dir / "foray.json", j.dump(2) + "\n"));
  return Status::Ok();
}

}  // namespace

Status write_foray(const World& world, const Foray& foray, const fs::path& out, const WriteForayOptions& o) {
  if (foray.frames.empty()) return Error(Code::invalid, "foray has no frames");
  if (o.camera.width < 16 || o.camera.height < 16 || o.camera.width > 8192 || o.camera.height > 8192)
    return Error(Code::invalid, "bad camera size {}x{}", o.camera.width, o.camera.height);
  std::error_code ec;
  if (fs::exists(out, ec)) return Error(Code::conflict, "'{}' already exists", out.string());
  XMAP_ASSIGN(fs::path tmp, detail::make_temp_sibling(out));
  Status s = write_all(world, foray, tmp, o);
  if (s.ok()) {
    fs::rename(tmp, out, ec);
    if (ec) s = Error(Code::io, "unable to rename '{}' to '{}': {}", tmp.string(), out.string(), ec.message());
  }
  if (!s.ok()) fs::remove_all(tmp, ec);
  return s;
}

}  // namespace xmap::world
