#include "xmap/vision/features.h"

#include <charconv>
#include <cstring>
#include <numeric>

#include <opencv2/features2d.hpp>

namespace xmap::vision {

std::string FeatureParams::serialize() const {
  return fmt::format("orb features={} scale={} levels={} fast={} edge={}", features, scale, levels, fast,
                     edge);
}

namespace {

template <typename T>
bool parse_number(std::string_view s, T& out) {
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && p == s.data() + s.size();
}

}  // namespace

Result<FeatureParams> FeatureParams::parse(std::string_view text) {
  FeatureParams p;
  if (text.substr(0, 4) != "orb ") return Error(Code::invalid, "features: only 'orb' is known, not '{}'", text);
  text.remove_prefix(4);
  const char* keys[] = {"features", "scale", "levels", "fast", "edge"};
  for (const char* key : keys) {
    size_t sp = text.find(' ');
    std::string_view field = text.substr(0, sp);
    text = sp == std::string_view::npos ? std::string_view() : text.substr(sp + 1);
    std::string prefix = std::string(key) + "=";
    if (field.substr(0, prefix.size()) != prefix) return Error(Code::invalid, "features: expected '{}'", prefix);
    field.remove_prefix(prefix.size());
    bool ok = std::string_view(key) == "scale" ? parse_number(field, p.scale)
              : std::string_view(key) == "features" ? parse_number(field, p.features)
              : std::string_view(key) == "levels"   ? parse_number(field, p.levels)
              : std::string_view(key) == "fast"     ? parse_number(field, p.fast)
                                                    : parse_number(field, p.edge);
    if (!ok) return Error(Code::invalid, "features: bad value for '{}'", key);
  }
  if (!text.empty()) return Error(Code::invalid, "features: unexpected '{}'", text);
  if (p.features < 16 || p.features > 20000 || !(p.scale > 1.0f && p.scale < 2.0f) || p.levels < 1 ||
      p.levels > 16 || p.fast < 1 || p.fast > 100 || p.edge < 16 || p.edge > 200)
    return Error(Code::invalid, "features: parameter out of range in '{}'", p.serialize());
  return p;
}

Features extract(const cv::Mat& gray, const FeatureParams& params) {
  // A detector per call: cv::ORB holds no state between images, and this keeps extraction
  // safe to run on several threads at once.
  cv::Ptr<cv::ORB> orb =
      cv::ORB::create(static_cast<int>(params.features), params.scale, static_cast<int>(params.levels),
                      static_cast<int>(params.edge), 0, 2, cv::ORB::HARRIS_SCORE, 31, static_cast<int>(params.fast));
  std::vector<cv::KeyPoint> kps;
  cv::Mat desc;
  orb->detectAndCompute(gray, cv::noArray(), kps, desc);
  Features f;
  if (kps.empty() || desc.empty()) return f;
  // OpenCV's order depends on its internal sort; fix one: by position, then octave.
  std::vector<uint32_t> order(kps.size());
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) {
    const cv::KeyPoint &ka = kps[a], &kb = kps[b];
    if (ka.pt.y != kb.pt.y) return ka.pt.y < kb.pt.y;
    if (ka.pt.x != kb.pt.x) return ka.pt.x < kb.pt.x;
    if (ka.octave != kb.octave) return ka.octave < kb.octave;
    return a < b;
  });
  f.keypoints.reserve(order.size());
  f.descriptors.resize(order.size() * 32);
  f.octave.reserve(order.size());
  for (size_t i = 0; i < order.size(); ++i) {
    const cv::KeyPoint& k = kps[order[i]];
    f.keypoints.emplace_back(k.pt.x, k.pt.y);
    f.octave.push_back(static_cast<uint8_t>(k.octave));
    std::memcpy(&f.descriptors[i * 32], desc.ptr<uint8_t>(static_cast<int>(order[i])), 32);
  }
  return f;
}

Descriptors to_descriptors(const Features& f) {
  Descriptors d;
  d.kind = "orb";
  d.size = 32;
  d.data = f.descriptors;
  return d;
}

}  // namespace xmap::vision
