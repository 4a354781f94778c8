#include "xmap/status.h"

namespace xmap {

const char* code_name(Code c) {
  switch (c) {
    case Code::ok: return "ok";
    case Code::invalid: return "invalid";
    case Code::not_found: return "not found";
    case Code::conflict: return "conflict";
    case Code::not_fast_forward: return "not fast-forward";
    case Code::locked: return "locked";
    case Code::corruption: return "corruption";
    case Code::not_repository: return "not a repository";
    case Code::io: return "i/o";
  }
  return "unknown";
}

Status Status::with_context(std::string_view prefix) const {
  if (ok()) return *this;
  return Status(code_, fmt::format("{}{}", prefix, message_));
}

}  // namespace xmap
