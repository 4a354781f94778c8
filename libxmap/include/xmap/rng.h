// The library's one random source: xoshiro256** (Blackman and Vigna), seeded through
// splitmix64, both written out here so that a seed gives the same numbers on every compiler,
// standard library and machine (std::*_distribution are implementation-defined). The library
// owns no generator: callers make one from a seed and pass it in.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace xmap {

// One step of splitmix64: advances `state` by the golden-ratio increment and returns the mixed
// value. Exposed for seeding and for tests against the published reference output.
uint64_t splitmix64(uint64_t& state);

class Rng {
 public:
  // The four state words are the first four splitmix64 outputs from `seed`, so every seed
  // (0 included) gives a non-zero state.
  explicit Rng(uint64_t seed);

  // The next 64 bits of xoshiro256**.
  uint64_t next();
  // Uniform on [0, 1): the top 53 bits of one next(), times 2^-53. Exactly one next().
  double uniform();
  // Uniform on {0, ..., n-1} without bias, by rejection: one next() in all but a fraction
  // (2^64 mod n) / 2^64 of calls, which draw again. n == 0 is a caller error: returns 0 and
  // draws nothing.
  size_t below(size_t n);
  // A generator for sub-stream `stream` (one per robot, say): a function of the seed this Rng
  // was built from and `stream` only, not of how far this one has been drawn, so forking
  // never disturbs this stream and the same (seed, stream) always gives the same child.
  // Distinct stream ids give unrelated seeds (splitmix64-mixed), not overlapping sequences.
  Rng fork(uint64_t stream) const;

  uint64_t seed() const { return seed_; }
  bool operator==(const Rng&) const = default;

 private:
  uint64_t seed_;
  std::array<uint64_t, 4> s_;
};

// FNV-1a, 64-bit, of the bytes of `name`: a seed derived from a robot or run name.
uint64_t seed_from(std::string_view name);

}  // namespace xmap
