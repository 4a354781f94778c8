#include "xmap/net/json.h"

#include <cmath>

namespace xmap::net {

std::string printable(std::string_view s, size_t max_len) {
  std::string out;
  for (char c : s) {
    if (out.size() >= max_len) {
      out += "...";
      break;
    }
    auto u = static_cast<unsigned char>(c);
    out += (u >= 0x20 && u < 0x7f) ? c : '?';
  }
  return out;
}

namespace {

using json = nlohmann::json;


// The reason without nlohmann's "[json.exception.parse_error.101] " prefix.
std::string short_reason(const char* what) {
  std::string_view w(what);
  if (!w.empty() && w.front() == '[') {
    auto close = w.find("] ");
    if (close != std::string_view::npos) w.remove_prefix(close + 2);
  }
  return printable(w, 160);
}

Result<const json*> field(const json& j, const char* key) {
  if (!j.is_object()) return Error(Code::invalid, "field '{}' missing: not an object", key);
  auto it = j.find(key);
  if (it == j.end()) return Error(Code::invalid, "field '{}' missing", key);
  return &*it;
}

}  // namespace

Result<json> parse_json(std::string_view text, size_t max_depth) {
  // Nesting is measured first so that a deep document never reaches the recursive parts of
  // nlohmann (its destructor and dump() recurse per level).
  size_t depth = 0;
  bool in_string = false, escaped = false;
  for (size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > max_depth) {
        return Error(Code::invalid, "invalid JSON: nested deeper than {} levels at byte {}", max_depth, i);
      }
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  try {
    return json::parse(text.begin(), text.end());
  } catch (const json::exception& e) {
    return Error(Code::invalid, "invalid JSON: {}", short_reason(e.what()));
  }
}

Result<std::string> get_string(const json& j, const char* key, size_t max_len) {
  XMAP_ASSIGN(const json* v, field(j, key));
  if (!v->is_string()) return Error(Code::invalid, "field '{}' is not a string", key);
  const auto& s = v->get_ref<const std::string&>();
  if (s.size() > max_len) {
    return Error(Code::invalid, "field '{}' longer than {} bytes", key, max_len);
  }
  return s;
}

Result<double> get_number(const json& j, const char* key, double lo, double hi) {
  XMAP_ASSIGN(const json* v, field(j, key));
  if (!v->is_number()) return Error(Code::invalid, "field '{}' is not a number", key);
  double d = v->get<double>();
  if (!std::isfinite(d)) return Error(Code::invalid, "field '{}' is not finite", key);
  if (d < lo || d > hi) return Error(Code::invalid, "field '{}' out of range [{}, {}]", key, lo, hi);
  return d;
}

Result<uint64_t> get_uint(const json& j, const char* key, uint64_t max) {
  XMAP_ASSIGN(const json* v, field(j, key));
  // nlohmann stores every integer literal without a minus sign as unsigned, so a signed
  // integer here is negative.
  if (v->is_number_integer() && !v->is_number_unsigned()) {
    return Error(Code::invalid, "field '{}' is negative", key);
  }
  if (!v->is_number_unsigned()) {
    return Error(Code::invalid, "field '{}' is not a non-negative integer", key);
  }
  uint64_t u = v->get<uint64_t>();
  if (u > max) return Error(Code::invalid, "field '{}' over {}", key, max);
  return u;
}

std::string dump_json(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

}  // namespace xmap::net
