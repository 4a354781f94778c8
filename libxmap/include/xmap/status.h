// Errors are values across the library boundary: every fallible call returns a Status or a
// Result<T>. The library never prints and never exits.
#pragma once

#include <cassert>
#include <string>
#include <utility>
#include <variant>

#include <fmt/format.h>

namespace xmap {

// One meaning per code. The CLI maps them to exit codes (see xmap(1)).
enum class Code {
  ok = 0,
  invalid,           // the caller's input is wrong (bad JSON, bad UUID, NaN pose, ...)
  not_found,         // a revision, node or file that does not exist
  conflict,          // the operation contradicts the repository's state
  not_fast_forward,  // a ref moved under us (compare-and-swap failed)
  locked,            // another process holds the lock
  corruption,        // an object in the repository is malformed
  not_repository,    // the path is not an xmap repository
  io,                // the operating system or libgit2 failed
};

const char* code_name(Code c);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(Code code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return {}; }

  bool ok() const { return code_ == Code::ok; }
  Code code() const { return code_; }
  const std::string& message() const { return message_; }

  // Prefixes the message with context, e.g. the input line: "nodes.jsonl:3: ".
  Status with_context(std::string_view prefix) const;

 private:
  Code code_ = Code::ok;
  std::string message_;
};

template <typename... Args>
Status Error(Code code, fmt::format_string<Args...> f, Args&&... args) {
  return Status(code, fmt::format(f, std::forward<Args>(args)...));
}

// A value or the Status that explains why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : v_(std::move(status)) { assert(!std::get<Status>(v_).ok()); }

  bool ok() const { return std::holds_alternative<T>(v_); }
  explicit operator bool() const { return ok(); }

  const Status& status() const {
    static const Status kOk;
    return ok() ? kOk : std::get<Status>(v_);
  }
  T& value() & { return std::get<T>(v_); }
  const T& value() const& { return std::get<T>(v_); }
  T&& value() && { return std::get<T>(std::move(v_)); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  std::variant<T, Status> v_;
};

}  // namespace xmap

// Returns early from the enclosing function when a Status is not ok.
#define XMAP_TRY(expr)                      \
  do {                                      \
    ::xmap::Status xmap_try_s_ = (expr);    \
    if (!xmap_try_s_.ok()) return xmap_try_s_; \
  } while (0)

#define XMAP_CONCAT_INNER(a, b) a##b
#define XMAP_CONCAT(a, b) XMAP_CONCAT_INNER(a, b)
// XMAP_ASSIGN(auto x, f()) declares x from a Result or returns its Status.
#define XMAP_ASSIGN(decl, expr) XMAP_ASSIGN_IMPL(XMAP_CONCAT(xmap_r_, __LINE__), decl, expr)
#define XMAP_ASSIGN_IMPL(tmp, decl, expr) \
  auto tmp = (expr);                      \
  if (!tmp.ok()) return tmp.status();     \
  decl = std::move(tmp).value()
