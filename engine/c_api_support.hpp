// Helpers for implementing the C API (engine/grasprt.h): convert a Status to
// a grasprt_error and make sure no exception crosses the boundary.
#pragma once

#include <exception>
#include <new>

#include "engine/grasprt.h"
#include "engine/status.hpp"

namespace grasprt {

// Fills `err` (may be null) and returns the C status code.
grasprt_status to_c_status(const Status& status, grasprt_error* err);

// Runs `fn` (returning Status) and converts any escaping exception (e.g.
// std::bad_alloc from a container) into an error instead of unwinding into C.
template <typename Fn>
grasprt_status c_api_call(grasprt_error* err, Fn&& fn) noexcept {
  try {
    return to_c_status(fn(), err);
  } catch (const std::bad_alloc&) {
    return to_c_status(make_error(ErrorCode::kOutOfMemory, "allocation failed"), err);
  } catch (const std::exception& e) {
    return to_c_status(make_error(ErrorCode::kInternal, e.what()), err);
  } catch (...) {
    return to_c_status(make_error(ErrorCode::kInternal, "unknown exception"), err);
  }
}

}  // namespace grasprt
