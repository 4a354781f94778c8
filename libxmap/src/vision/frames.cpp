#include "xmap/vision/frames.h"

#include <algorithm>
#include <filesystem>
#include <system_error>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

namespace xmap::vision {

namespace fs = std::filesystem;

namespace {

bool is_image_name(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".pgm" || ext == ".ppm" || ext == ".pnm";
}

Result<cv::Mat> read_gray(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return Error(Code::invalid, "'{}' is not a file", path);
  cv::Mat img = cv::imread(path, cv::IMREAD_GRAYSCALE);
  if (img.empty()) return Error(Code::invalid, "'{}' is not a readable image", path);
  return img;
}

class ImageFiles final : public FrameSource {
 public:
  explicit ImageFiles(std::vector<std::string> files) : files_(std::move(files)) {}
  size_t size_hint() const override { return files_.size(); }
  Result<bool> next(cv::Mat* gray, std::string* name) override {
    if (next_ == files_.size()) return false;
    const std::string& f = files_[next_++];
    XMAP_ASSIGN(*gray, read_gray(f));
    *name = fs::path(f).filename().string();
    return true;
  }

 private:
  std::vector<std::string> files_;
  size_t next_ = 0;
};

class Video final : public FrameSource {
 public:
  explicit Video(cv::VideoCapture cap) : cap_(std::move(cap)) {}
  size_t size_hint() const override { return 0; }
  Result<bool> next(cv::Mat* gray, std::string* name) override {
    cv::Mat frame;
    if (!cap_.read(frame) || frame.empty()) return false;
    if (frame.channels() == 1)
      *gray = frame;
    else
      cv::cvtColor(frame, *gray, cv::COLOR_BGR2GRAY);
    *name = fmt::format("frame-{:06}", index_++);
    return true;
  }

 private:
  cv::VideoCapture cap_;
  size_t index_ = 0;
};

}  // namespace

Result<std::vector<std::string>> list_images(const std::string& dir) {
  std::error_code ec;
  std::vector<std::string> files;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
    if (it->is_regular_file(ec) && is_image_name(it->path())) files.push_back(it->path().string());
  if (ec) return Error(Code::io, "cannot list '{}': {}", dir, ec.message());
  std::sort(files.begin(), files.end());
  return files;
}

Result<std::unique_ptr<FrameSource>> open_frames(const std::string& path) {
  std::error_code ec;
  fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) return Error(Code::not_found, "'{}' does not exist", path);
  if (fs::is_directory(st)) {
    XMAP_ASSIGN(std::vector<std::string> files, list_images(path));
    if (files.empty()) return Error(Code::invalid, "'{}' holds no images (PNG, JPEG, PGM/PPM)", path);
    return std::unique_ptr<FrameSource>(std::make_unique<ImageFiles>(std::move(files)));
  }
  if (is_image_name(path))
    return std::unique_ptr<FrameSource>(std::make_unique<ImageFiles>(std::vector<std::string>{path}));
  // FFmpeg only: the other backends (GStreamer) print to stderr when a file is not a video.
  cv::VideoCapture cap(path, cv::CAP_FFMPEG);
  if (!cap.isOpened()) return Error(Code::invalid, "'{}' is neither an image nor a video OpenCV can read", path);
  return std::unique_ptr<FrameSource>(std::make_unique<Video>(std::move(cap)));
}

}  // namespace xmap::vision
