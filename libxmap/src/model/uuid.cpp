#include "xmap/model/uuid.h"

#include "xmap/hex.h"

namespace xmap {

std::optional<Uuid> Uuid::parse(std::string_view text) {
  if (text.size() != 36) return std::nullopt;
  if (text[8] != '-' || text[13] != '-' || text[18] != '-' || text[23] != '-') return std::nullopt;
  Uuid u;
  static constexpr size_t kGroups[5][3] = {{0, 8, 0}, {9, 4, 4}, {14, 4, 6}, {19, 4, 8}, {24, 12, 10}};
  for (const auto& g : kGroups) {
    if (!from_hex(text.substr(g[0], g[1]), std::span(u.bytes).subspan(g[2], g[1] / 2)))
      return std::nullopt;
  }
  return u;
}

Uuid Uuid::random(std::mt19937_64& rng) {
  Uuid u;
  for (size_t i = 0; i < 16; i += 8) {
    uint64_t v = rng();
    __builtin_memcpy(u.bytes.data() + i, &v, 8);
  }
  u.bytes[6] = static_cast<uint8_t>((u.bytes[6] & 0x0f) | 0x40);  // version 4
  u.bytes[8] = static_cast<uint8_t>((u.bytes[8] & 0x3f) | 0x80);  // RFC 4122 variant
  return u;
}

std::string Uuid::to_string() const {
  std::string h = to_hex(bytes);
  std::string out;
  out.reserve(36);
  out.append(h, 0, 8).append(1, '-').append(h, 8, 4).append(1, '-').append(h, 12, 4);
  out.append(1, '-').append(h, 16, 4).append(1, '-').append(h, 20, 12);
  return out;
}

bool Uuid::is_nil() const {
  for (uint8_t b : bytes)
    if (b) return false;
  return true;
}

}  // namespace xmap
