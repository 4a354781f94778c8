// Hex encoding and SHA-1, shared by the model (fan-out) and storage (object ids).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace xmap {

// Lowercase hex of the bytes.
std::string to_hex(std::span<const uint8_t> bytes);
// Parses exactly 2*out.size() hex digits (either case). False on any other input.
bool from_hex(std::string_view text, std::span<uint8_t> out);

using Sha1 = std::array<uint8_t, 20>;

// Incremental SHA-1 (OpenSSL). git's object ids are SHA-1 of "TYPE SIZE\0" + content.
class Sha1Hasher {
 public:
  Sha1Hasher();
  ~Sha1Hasher();
  Sha1Hasher(const Sha1Hasher&) = delete;
  Sha1Hasher& operator=(const Sha1Hasher&) = delete;
  void update(const void* data, size_t size);
  Sha1 finish();

 private:
  void* ctx_;
};

Sha1 sha1(std::span<const uint8_t> bytes);

}  // namespace xmap
