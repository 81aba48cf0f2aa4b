// libFuzzer target: the converter's strict safetensors header parser.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>

#include "weights/safetensors.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto buf = std::unique_ptr<uint8_t[]>(new uint8_t[size ? size : 1]);
  if (size) std::memcpy(buf.get(), data, size);
  auto h = grasprt::weights::parse_safetensors(reinterpret_cast<const std::byte*>(buf.get()), size,
                                               "fuzz");
  if (h) {
    for (const auto& t : h->tensors) {
      if (t.byte_length > 0) {
        volatile uint8_t last = buf[t.offset + t.byte_length - 1];  // must be in bounds
        (void)last;
      }
    }
  }
  return 0;
}
