// Feature extraction for the localiser: ORB (OpenCV 4.6), with parameters that are part of the
// repository format, so every robot of a fleet extracts the same kind of feature.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "xmap/model/node.h"
#include "xmap/status.h"

namespace xmap::vision {

// ORB with a low FAST threshold: it degrades most gently under lighting change (design notes).
struct FeatureParams {
  uint32_t features = 1000;  // 1000..2000 suits 640x480
  float scale = 1.2f;        // pyramid scale factor
  uint32_t levels = 8;       // pyramid levels
  uint32_t fast = 12;        // FAST threshold; ORB retries at 5 where a cell has too few corners
  uint32_t edge = 19;        // border left out (ORB's patch size 31 needs >= 16)

  // "orb features=1000 scale=1.2 levels=8 fast=12 edge=19": the form the format file keeps.
  std::string serialize() const;
  static Result<FeatureParams> parse(std::string_view text);
  bool operator==(const FeatureParams&) const = default;
};

// What one image shows: keypoints (pixels) and 32-byte descriptors, one per keypoint, in a
// deterministic order; `response` and `octave` for anyone who wants to re-rank them.
struct Features {
  std::vector<Eigen::Vector2f> keypoints;
  std::vector<uint8_t> descriptors;  // count() * 32 bytes
  std::vector<uint8_t> octave;
  uint32_t count() const { return static_cast<uint32_t>(keypoints.size()); }
};

// Detects and describes `gray` (CV_8UC1). Deterministic for one OpenCV build.
Features extract(const cv::Mat& gray, const FeatureParams& params);

// The node's descriptors in the model's form ("orb", 32 bytes each).
Descriptors to_descriptors(const Features& f);

}  // namespace xmap::vision
