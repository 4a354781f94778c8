#include "xmap/model/base64.h"

#include <array>

namespace xmap {
namespace {

constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

constexpr std::array<uint8_t, 256> make_table() {
  std::array<uint8_t, 256> t{};
  for (auto& v : t) v = 0xff;
  for (int i = 0; i < 64; ++i) t[static_cast<uint8_t>(kAlphabet[i])] = static_cast<uint8_t>(i);
  return t;
}
constexpr auto kTable = make_table();

}  // namespace

void base64_encode(std::span<const uint8_t> in, std::string& out) {
  size_t base = out.size();
  out.resize(base + (in.size() + 2) / 3 * 4);
  char* o = out.data() + base;
  size_t i = 0;
  for (; i + 3 <= in.size(); i += 3) {
    uint32_t v = uint32_t(in[i]) << 16 | uint32_t(in[i + 1]) << 8 | in[i + 2];
    *o++ = kAlphabet[v >> 18];
    *o++ = kAlphabet[(v >> 12) & 63];
    *o++ = kAlphabet[(v >> 6) & 63];
    *o++ = kAlphabet[v & 63];
  }
  if (size_t rest = in.size() - i) {
    uint32_t v = uint32_t(in[i]) << 16 | (rest == 2 ? uint32_t(in[i + 1]) << 8 : 0);
    *o++ = kAlphabet[v >> 18];
    *o++ = kAlphabet[(v >> 12) & 63];
    *o++ = rest == 2 ? kAlphabet[(v >> 6) & 63] : '=';
    *o++ = '=';
  }
}

bool base64_decode(std::string_view in, std::vector<uint8_t>& out) {
  if (in.size() % 4) return false;
  if (in.empty()) return true;
  size_t pad = in.back() == '=' ? (in[in.size() - 2] == '=' ? 2 : 1) : 0;
  size_t full = in.size() / 4 - (pad ? 1 : 0);
  size_t base = out.size();
  out.resize(base + in.size() / 4 * 3 - pad);
  uint8_t* o = out.data() + base;
  const auto* p = reinterpret_cast<const uint8_t*>(in.data());
  uint32_t bad = 0;
  for (size_t g = 0; g < full; ++g, p += 4) {
    uint32_t a = kTable[p[0]], b = kTable[p[1]], c = kTable[p[2]], d = kTable[p[3]];
    bad |= a | b | c | d;
    uint32_t v = a << 18 | b << 12 | c << 6 | d;
    *o++ = static_cast<uint8_t>(v >> 16);
    *o++ = static_cast<uint8_t>(v >> 8);
    *o++ = static_cast<uint8_t>(v);
  }
  if (bad & 0x80) return false;  // 0xff marks a character outside the alphabet
  if (pad) {
    uint32_t a = kTable[p[0]], b = kTable[p[1]];
    uint32_t c = pad == 1 ? kTable[p[2]] : 0;
    if ((a | b | c) & 0x80) return false;
    uint32_t v = a << 18 | b << 12 | c << 6;
    if (pad == 2 && (v & 0xffff)) return false;  // unused bits must be zero
    if (pad == 1 && (v & 0xff)) return false;
    *o++ = static_cast<uint8_t>(v >> 16);
    if (pad == 1) *o++ = static_cast<uint8_t>(v >> 8);
  }
  return true;
}

}  // namespace xmap
