// RFC 4648 base64 with padding, strict: decoding rejects anything encoding would not write.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace xmap {

void base64_encode(std::span<const uint8_t> in, std::string& out);
// Appends the decoded bytes to `out`. False on a bad character, bad length, misplaced padding or
// non-zero unused bits.
bool base64_decode(std::string_view in, std::vector<uint8_t>& out);

}  // namespace xmap
