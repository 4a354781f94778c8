// 128-bit node identifiers in canonical lowercase 8-4-4-4-12 text.
#pragma once

#include <array>
#include <compare>
#include <cstdint>
#include <functional>
#include <optional>
#include <random>
#include <string>
#include <string_view>

namespace xmap {

struct Uuid {
  std::array<uint8_t, 16> bytes{};

  // Parses the 36-character 8-4-4-4-12 form. Upper-case hex digits are accepted (RFC 4122
  // says parsers should); to_string() always writes lower case. nullopt on anything else.
  static std::optional<Uuid> parse(std::string_view text);
  // A random version-4 UUID from the caller's generator (the library owns no randomness).
  static Uuid random(std::mt19937_64& rng);

  std::string to_string() const;
  bool is_nil() const;

  auto operator<=>(const Uuid&) const = default;
  bool operator==(const Uuid&) const = default;
};

struct UuidHash {
  size_t operator()(const Uuid& u) const {
    uint64_t a, b;
    static_assert(sizeof(a) * 2 == sizeof(u.bytes));
    __builtin_memcpy(&a, u.bytes.data(), 8);
    __builtin_memcpy(&b, u.bytes.data() + 8, 8);
    return std::hash<uint64_t>()(a ^ (b * 0x9e3779b97f4a7c15ULL));
  }
};

}  // namespace xmap
