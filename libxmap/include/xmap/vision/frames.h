// Where frames come from: a directory of images in name order (PNG, JPEG, PGM/PPM), a single
// image, or a video file that OpenCV's videoio reads. Frames are delivered grey, 8-bit.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "xmap/status.h"

namespace xmap::vision {

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Frames in the source, when known in advance (directories and images), else 0.
  virtual size_t size_hint() const = 0;
  // The next frame into `gray` and its name (file name, or "frame-000012" for video);
  // false at the end. Code::invalid when a file is not a readable image.
  virtual Result<bool> next(cv::Mat* gray, std::string* name) = 0;
};

// A directory (its image files by name; other files are ignored; none is Code::invalid),
// an image file, or a video file. Code::not_found when `path` does not exist.
Result<std::unique_ptr<FrameSource>> open_frames(const std::string& path);

// The image files of a directory, by name, with the extensions open_frames accepts.
Result<std::vector<std::string>> list_images(const std::string& dir);

}  // namespace xmap::vision
