// Reading JSON that came over the network: every document is untrusted, so parsing is bounded
// (nesting depth) and every field is read through a typed getter that checks its type and
// range and names the field when it refuses.
#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "xmap/status.h"

namespace xmap::net {

// Parses one JSON document (any value; surrounding whitespace allowed, nothing else after it).
// Code::invalid with a short reason ("syntax error at byte 7", "nested deeper than 16
// levels", "invalid UTF-8 in a string") for anything else. Depth counts open arrays and
// objects: "[]" is 1 deep, "[[1]]" 2, a scalar 0. The depth is checked before nlohmann's
// parser runs, so a hostile "[[[[..." costs one linear scan.
Result<nlohmann::json> parse_json(std::string_view text, size_t max_depth = 16);

// Typed getters for a field of the object `j`. Each refuses with Code::invalid and a message
// naming the field: "field 'price' missing", "field 'price' is not a number", "field 'price'
// out of range [0, 1e6]". `j` that is not an object is refused the same way ("field 'price'
// missing: not an object").

// A string of at most `max_len` bytes (UTF-8 was checked by parse_json).
Result<std::string> get_string(const nlohmann::json& j, const char* key, size_t max_len);

// A finite number in [lo, hi] (integers are accepted and converted).
Result<double> get_number(const nlohmann::json& j, const char* key, double lo, double hi);

// A non-negative integer written without fraction or exponent ("3", not "3.0" or "3e0"), at
// most `max`.
Result<uint64_t> get_uint(const nlohmann::json& j, const char* key, uint64_t max = UINT64_MAX);

// j.dump() that never throws: invalid UTF-8 in strings is replaced by U+FFFD (nlohmann's
// dump() throws on it by default, and error messages may quote bytes a peer sent).
std::string dump_json(const nlohmann::json& j);

// Text that came from a peer (a path, a parser's quote of the bytes around an error, an
// exception message), made safe for a log line or a Status: printable ASCII only (others
// become '?'), at most `max_len` characters then "...".
std::string printable(std::string_view s, size_t max_len = 200);

}  // namespace xmap::net
