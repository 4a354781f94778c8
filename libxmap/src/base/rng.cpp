#include "xmap/rng.h"

#include <bit>

namespace xmap {

uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

Rng::Rng(uint64_t seed) : seed_(seed) {
  uint64_t sm = seed;
  for (auto& w : s_) w = splitmix64(sm);
}

uint64_t Rng::next() {
  const uint64_t result = std::rotl(s_[1] * 5, 7) * 9;
  const uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0];
  s_[3] ^= s_[1];
  s_[1] ^= s_[2];
  s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = std::rotl(s_[3], 45);
  return result;
}

double Rng::uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }

size_t Rng::below(size_t n) {
  if (n == 0) return 0;
  const uint64_t bound = n;
  // Values below 2^64 mod n would make the low residues one more likely than the rest.
  const uint64_t threshold = (0 - bound) % bound;
  for (;;) {
    uint64_t r = next();
    if (r >= threshold) return static_cast<size_t>(r % bound);
  }
}

Rng Rng::fork(uint64_t stream) const {
  // Mixing the stream id before combining keeps (seed, stream) and (seed + 1, stream - 1)
  // apart; a second mix spreads the combination over all 64 bits.
  uint64_t a = stream ^ 0x6a09e667f3bcc909ULL;
  uint64_t mixed = splitmix64(a);
  uint64_t b = seed_ ^ mixed;
  return Rng(splitmix64(b));
}

uint64_t seed_from(std::string_view name) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : name) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  return h;
}

}  // namespace xmap
