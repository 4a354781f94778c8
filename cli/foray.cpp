// Forays read from disk and driven through the localiser: the part of the seeing commands
// that needs OpenCV's image and video I/O (linked only into xmap-vision).
#include <unistd.h>

#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vision.h"
#include "xmap/vision/pipeline.h"

namespace xmap::cli {

namespace fs = std::filesystem;

namespace {

Status read_lines(const std::string& path, const std::function<Status(std::istringstream&, size_t)>& line_fn) {
  XMAP_ASSIGN(std::string text, read_file(path, size_t{256} << 20));
  std::istringstream in(text);
  std::string line;
  size_t no = 0;
  while (std::getline(in, line)) {
    ++no;
    size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ls(line);
    Status s = line_fn(ls, no);
    if (!s.ok()) return s.with_context(fmt::format("{}:{}: ", path, no));
  }
  return Status::Ok();
}

Status read_poses(const std::string& path, std::map<std::string, Pose>& out) {
  return read_lines(path, [&](std::istringstream& ls, size_t) -> Status {
    std::string name;
    double v[7];
    ls >> name;
    for (double& x : v) ls >> x;
    std::string rest;
    if (ls.fail() || (ls >> rest)) return Error(Code::invalid, "want 'NAME tx ty tz qx qy qz qw'");
    for (double x : v)
      if (!std::isfinite(x)) return Error(Code::invalid, "not a finite number");
    Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (std::abs(q.norm() - 1) > 1e-3) return Error(Code::invalid, "the quaternion is not of unit length");
    Pose p;
    p.translation = Eigen::Vector3d(v[0], v[1], v[2]);
    p.rotation = q.normalized();
    if (!out.emplace(name, p).second) return Error(Code::invalid, "frame '{}' given twice", name);
    return Status::Ok();
  });
}

}  // namespace

Result<ForayTables> read_foray_tables(const ForayInput& in) {
  ForayTables t;
  if (!in.calib.empty()) {
    XMAP_ASSIGN(t.camera, vision::Intrinsics::load(in.calib));
    t.camera_given = true;
  }
  if (!in.odometry.empty()) XMAP_TRY(read_poses(in.odometry, t.odometry));
  if (!in.truth.empty()) XMAP_TRY(read_poses(in.truth, t.truth));
  if (!in.labels.empty())
    XMAP_TRY(read_lines(in.labels, [&](std::istringstream& ls, size_t) -> Status {
      std::string name, label, rest;
      if (!(ls >> name >> label) || (ls >> rest)) return Error(Code::invalid, "want 'NAME PRODUCT'");
      if (label.size() > 64) return Error(Code::invalid, "product label longer than 64 bytes");
      t.labels[name] = label;
      return Status::Ok();
    }));
  if (!in.gps.empty())
    XMAP_TRY(read_lines(in.gps, [&](std::istringstream& ls, size_t) -> Status {
      std::string name, rest;
      double x, y;
      if (!(ls >> name >> x >> y) || (ls >> rest) || !std::isfinite(x) || !std::isfinite(y))
        return Error(Code::invalid, "want 'NAME X Y'");
      t.gps[name] = {x, y};
      return Status::Ok();
    }));
  return t;
}

PoseError pose_error(const Pose& e, const Pose& t) {
  PoseError r;
  r.metres = (e.translation - t.translation).norm();
  r.degrees = e.rotation.angularDistance(t.rotation) * 180.0 / M_PI;
  return r;
}

Progress::Progress(Context& ctx, std::string what, size_t total)
    : tty_(ctx.err == &std::cerr && ::isatty(2)), what_(std::move(what)), total_(total) {}

Progress::~Progress() {
  if (tty_ && last_ != size_t(-1)) std::cerr << "\n";
}

void Progress::tick(size_t done) {
  if (!tty_) return;
  size_t pct = total_ ? done * 100 / total_ : 0;
  if (pct == last_ && total_) return;
  last_ = pct;
  if (total_) {
    size_t w = 30, fill = pct * w / 100;
    std::cerr << "\r" << what_ << " [" << std::string(fill, '#') << std::string(w - fill, ' ') << "] " << done << "/"
              << total_ << std::flush;
  } else {
    std::cerr << "\r" << what_ << " " << done << std::flush;
  }
}

namespace {

// Depth for one frame: a depth image of the same name (16-bit millimetres or 32-bit metres),
// or stereo disparity (semi-global matching) with the right image of the same name.
Result<cv::Mat> frame_depth(const ForayInput& in, const std::string& name, const cv::Mat& left,
                            const vision::Intrinsics& k, double baseline) {
  if (!in.depth.empty()) {
    std::string path = (fs::path(in.depth) / name).string();
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return Error(Code::invalid, "no depth image '{}' for frame '{}'", path, name);
    cv::Mat d = cv::imread(path, cv::IMREAD_UNCHANGED);
    if (d.empty()) return Error(Code::invalid, "no depth image '{}' for frame '{}'", path, name);
    if (d.channels() != 1 || (d.type() != CV_16U && d.type() != CV_32F))
      return Error(Code::invalid, "depth image '{}' is not 16-bit millimetres or 32-bit metres", path);
    if (d.size() != left.size()) return Error(Code::invalid, "depth image '{}' is not the frame's size", path);
    return d;
  }
  if (!in.right.empty()) {
    std::string path = (fs::path(in.right) / name).string();
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return Error(Code::invalid, "no right image '{}' for frame '{}'", path, name);
    cv::Mat r = cv::imread(path, cv::IMREAD_GRAYSCALE);
    if (r.empty()) return Error(Code::invalid, "no right image '{}' for frame '{}'", path, name);
    if (r.size() != left.size()) return Error(Code::invalid, "right image '{}' is not the frame's size", path);
    auto sgbm = cv::StereoSGBM::create(0, 64, 7, 8 * 49, 32 * 49, 1, 0, 10, 100, 2);
    cv::Mat disp;
    sgbm->compute(left, r, disp);
    cv::Mat depth(left.size(), CV_32F, cv::Scalar(0));
    for (int y = 0; y < disp.rows; ++y)
      for (int x = 0; x < disp.cols; ++x) {
        double dv = disp.at<int16_t>(y, x) / 16.0;
        if (dv > 0.5) depth.at<float>(y, x) = static_cast<float>(k.fx * baseline / dv);
      }
    return depth;
  }
  return cv::Mat();
}

}  // namespace

Status drive_foray(Context& ctx, const ForayInput& in, const ForayTables& tables, const vision::Localiser& loc,
                   vision::Foray& foray, bool want_truth_quality,
                   const std::function<void(const vision::ForayFrame&, const vision::FrameOutcome&)>& on_frame) {
  auto opened = vision::open_frames(in.frames);
  if (!opened.ok())  // a path the user gave that is not there is their mistake, not a failure
    return opened.status().code() == Code::not_found ? Status(Code::invalid, opened.status().message())
                                                     : opened.status();
  std::unique_ptr<vision::FrameSource> source = std::move(opened).value();
  double baseline = 0;
  if (!in.right.empty()) {
    if (in.calib.empty()) return Error(Code::invalid, "--right needs --calib with a 'baseline' (metres)");
    cv::FileStorage fs(in.calib, cv::FileStorage::READ);
    if (!fs.isOpened() || fs["baseline"].empty()) return Error(Code::invalid, "'{}' has no 'baseline'", in.calib);
    fs["baseline"] >> baseline;
    if (!(baseline > 0)) return Error(Code::invalid, "'{}': baseline must be positive", in.calib);
  }
  const size_t total = source->size_hint();
  Progress progress(ctx, "frames", total);
  // Reading is sequential (a video decodes in order); features are made on every core.
  std::mutex read_mu;
  std::condition_variable read_cv;
  size_t read_turn = 0;
  // Frames are made on several threads, so failures can come in any order; the one reported
  // is that of the earliest frame, as a sequential reader would have met it.
  Status failure;
  size_t failure_at = std::numeric_limits<size_t>::max();
  std::mutex fail_mu;
  auto fail = [&](size_t i, Status s) {
    std::lock_guard lock(fail_mu);
    if (i < failure_at) {
      failure_at = i;
      failure = std::move(s);
    }
  };
  struct Made {
    vision::ForayFrame frame;
  };
  std::function<std::optional<Made>(size_t)> make = [&](size_t i) -> std::optional<Made> {
    cv::Mat gray;
    std::string name;
    {
      std::unique_lock lock(read_mu);
      read_cv.wait(lock, [&] { return read_turn == i; });
      auto more = source->next(&gray, &name);
      ++read_turn;
      read_cv.notify_all();
      if (!more.ok()) {
        fail(i, more.status());
        return std::nullopt;
      }
      if (!*more) return std::nullopt;
    }
    vision::Intrinsics k = tables.camera_given ? tables.camera : vision::Intrinsics::guess(gray.cols, gray.rows);
    auto depth = frame_depth(in, name, gray, k, baseline);
    if (!depth.ok()) {
      fail(i, depth.status());
      return std::nullopt;
    }
    Made m;
    m.frame.name = name;
    m.frame.view = loc.make_view(gray, k, depth->empty() ? nullptr : &*depth, nullptr);
    return m;
  };
  size_t done = 0;
  std::function<bool(size_t, Made&&)> consume = [&](size_t i, Made&& m) -> bool {
    vision::ForayFrame& f = m.frame;
    if (!tables.odometry.empty()) {
      auto it = tables.odometry.find(f.name);
      if (it == tables.odometry.end()) {
        fail(i, Error(Code::invalid, "'{}' has no line for frame '{}'", in.odometry, f.name));
        return false;
      }
      if (i > 0) f.odometry = it->second;
    }
    if (auto it = tables.labels.find(f.name); it != tables.labels.end()) f.product = it->second;
    // GPS is kept with new nodes for the product policy of the market (issue 5) to read.
    if (auto it = tables.gps.find(f.name); it != tables.gps.end()) {
      f.quality["gps_x"] = it->second.first;
      f.quality["gps_y"] = it->second.second;
    }
    if (want_truth_quality) {
      auto it = tables.truth.find(f.name);
      if (it != tables.truth.end()) vision::set_truth(f.quality, it->second);
    }
    f.time = static_cast<double>(i);
    vision::FrameOutcome o = foray.step(f);
    if (on_frame) on_frame(f, o);
    progress.tick(++done);
    return true;
  };
  const size_t n = total ? total : std::numeric_limits<size_t>::max();
  unsigned workers = std::max(1u, std::thread::hardware_concurrency());
  vision::pipeline<Made>(n, workers, 2 * workers, make, consume);
  if (!failure.ok()) return failure;
  if (done == 0) return Error(Code::invalid, "'{}' gave no frames", in.frames);
  return Status::Ok();
}

}  // namespace xmap::cli
