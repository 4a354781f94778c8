// What the world's translation units share: its data and a seeded random source whose
// every draw is integer or basic IEEE arithmetic, so the same seed gives the same numbers on
// any machine (std::*_distribution is implementation-defined).
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "xmap/world/world.h"

namespace xmap::world {
namespace detail {

inline uint64_t splitmix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

inline uint64_t mix(uint64_t a, uint64_t b) { return splitmix64(a ^ splitmix64(b)); }

inline uint64_t hash_string(std::string_view s) {
  uint64_t h = 0xcbf29ce484222325ULL;  // FNV-1a
  for (char c : s) h = (h ^ uint8_t(c)) * 0x100000001b3ULL;
  return h;
}

class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed) {}
  uint64_t next() { return splitmix64(s_++ * 0x2545f4914f6cdd1dULL); }
  // [0, 1) with 53 bits.
  double uniform() { return double(next() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  int below(int n) { return int(uniform() * n); }
  bool chance(double p) { return uniform() < p; }
  // Irwin-Hall: the sum of 12 uniforms less 6 has mean 0 and variance exactly 1.
  double normal() {
    double s = 0;
    for (int i = 0; i < 12; ++i) s += uniform();
    return s - 6.0;
  }

 private:
  uint64_t s_;
};

struct Texture {
  std::string file;               // relative to the world directory: "textures/0001.jpg"
  std::vector<uint8_t> encoded;   // the file's bytes: what make() decoded is what load() reads
  std::string mask_file;          // "" or "textures/0001-mask.png"
  std::vector<uint8_t> mask_encoded;
  double chroma = 0;              // mean (R - B) / 255 of the photographs it came from
  std::vector<cv::Mat> levels;    // grey pyramid, levels[0] full resolution
  cv::Mat mask;                   // CV_8UC1, 255 = solid; empty when fully solid
};

struct WorldData {
  uint64_t seed = 0;
  double ppm = 40;
  std::vector<StreetSpec> catalogue;
  std::vector<Street> streets;
  std::vector<Surface> surfaces;
  std::vector<Texture> textures;
  std::vector<std::string> photos;
};

// A fresh directory beside `dir`, "DIR.tmp-XXXXXX", to fill and rename onto `dir`.
Result<std::filesystem::path> make_temp_sibling(const std::filesystem::path& dir);

// Decodes `t.encoded` (and its mask) into its pyramid. False when a file does not decode.
bool decode_texture(Texture& t);

}  // namespace detail
}  // namespace xmap::world
