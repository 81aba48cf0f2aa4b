// grasprt status and error type: one code plus a message that names what is
// wrong (file, tensor, byte offset, expected vs found).
//
// Internal C++ code returns Status or Result<T>; nothing throws across module
// boundaries and no exception escapes a public C entry point (engine/c_api.h).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace grasprt {

// Stable numeric values: they are part of the C API and never reused.
enum class ErrorCode : int32_t {
  kOk = 0,
  kInvalidArgument = 1,   // a caller passed something malformed (shape, flag, value)
  kNotFound = 2,          // a named thing (file, tensor, metadata key, word) is absent
  kIo = 3,                // open/read/write/mmap failed at the OS level
  kCorruptFile = 4,       // a file's bytes break the format's rules
  kUnsupported = 5,       // well-formed but not handled (newer major version, dtype)
  kChecksumMismatch = 6,  // a CRC did not match
  kOutOfRange = 7,        // an index, count or size is outside its bound
  kShapeMismatch = 8,     // tensors whose shapes do not agree
  kOutOfMemory = 9,       // an allocation failed
  kNoConvergence = 10,    // an iterative method stopped without meeting its criteria
  kInternal = 11,         // a broken invariant inside grasprt (a bug)
};

std::string_view error_code_name(ErrorCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  Status(ErrorCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status ok() { return {}; }
  bool is_ok() const { return code_ == ErrorCode::kOk; }
  explicit operator bool() const { return is_ok(); }
  ErrorCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "corrupt_file: tensor 'w' at byte 4096: ..." for logs and CLI output.
  std::string to_string() const;

  // Prepends context ("while loading 'model.grw': ") to a failed status.
  Status& with_context(std::string_view context);

 private:
  ErrorCode code_ = ErrorCode::kOk;
  std::string message_;
};

// A value or the error that prevented it.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : v_(std::move(status)) {}

  bool is_ok() const { return std::holds_alternative<T>(v_); }
  explicit operator bool() const { return is_ok(); }
  const Status& status() const {
    static const Status kOkStatus;
    return is_ok() ? kOkStatus : std::get<Status>(v_);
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

Status make_error(ErrorCode code, std::string message);

}  // namespace grasprt

// Propagates a failed Status (or the Status of a failed Result) to the caller.
#define GRASPRT_RETURN_IF_ERROR(expr)             \
  do {                                            \
    auto _grasprt_st = (expr);                    \
    if (!_grasprt_st.is_ok()) return _grasprt_st; \
  } while (0)

#define GRASPRT_CONCAT_INNER(a, b) a##b
#define GRASPRT_CONCAT(a, b) GRASPRT_CONCAT_INNER(a, b)
// Declares `lhs` from a Result<T> expression, or returns its error.
#define GRASPRT_ASSIGN_OR_RETURN(lhs, expr) \
  GRASPRT_ASSIGN_OR_RETURN_IMPL(GRASPRT_CONCAT(_grasprt_r, __LINE__), lhs, expr)
#define GRASPRT_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                  \
  if (!tmp.is_ok()) return tmp.status();              \
  lhs = std::move(tmp).value()
