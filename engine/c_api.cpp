#include <cstring>

#include "engine/c_api_support.hpp"
#include "engine/threads.hpp"
#include "engine/version.hpp"

namespace grasprt {

grasprt_status to_c_status(const Status& status, grasprt_error* err) {
  const auto code = static_cast<grasprt_status>(status.code());
  if (err != nullptr) {
    err->code = code;
    const std::string& m = status.message();
    const size_t n = m.size() < sizeof(err->message) - 1 ? m.size() : sizeof(err->message) - 1;
    std::memcpy(err->message, m.data(), n);
    err->message[n] = '\0';
  }
  return code;
}

}  // namespace grasprt

extern "C" {

const char* grasprt_version(void) {
  return grasprt::kVersion;
}

grasprt_status grasprt_set_num_threads(int threads, grasprt_error* err) {
  return grasprt::c_api_call(err, [&]() -> grasprt::Status {
    if (threads < 1) {
      return grasprt::make_error(grasprt::ErrorCode::kInvalidArgument,
                                 "thread count must be >= 1, got " + std::to_string(threads));
    }
    grasprt::set_num_threads(threads);
    return grasprt::Status::ok();
  });
}

}  // extern "C"
