// libFuzzer target: WeightsFile::from_memory on arbitrary bytes, then every
// accessor a model would call. Any crash, sanitizer report or leak fails.
//
// Random mutations almost never keep the header CRC valid, which would stop
// the fuzzer at the checksum. So each input is tried twice: as is, and
// "resealed" (file_bytes set to the input size and the header CRC
// recomputed, as a forger would), which lets mutations reach every later
// rule. The reader itself has no fuzzing-only code path.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>

#include "weights/crc32c.hpp"
#include "weights/format.hpp"
#include "weights/reader.hpp"

using namespace grasprt;
using namespace grasprt::weights;

namespace {

void reseal(uint8_t* d, size_t size) {
  if (size < kPreambleBytes) return;
  const uint64_t file_bytes = size;
  std::memcpy(d + preamble::kFileBytes, &file_bytes, 8);
  uint64_t header_bytes = 0;
  std::memcpy(&header_bytes, d + preamble::kHeaderBytes, 8);
  if (header_bytes < kPreambleBytes || header_bytes > size) return;
  std::memset(d + preamble::kHeaderCrc, 0, 4);
  const uint32_t crc = crc32c(d, static_cast<size_t>(header_bytes));
  std::memcpy(d + preamble::kHeaderCrc, &crc, 4);
}

void exercise(const std::shared_ptr<uint8_t[]>& buf, size_t size, Verify mode) {
  auto f = WeightsFile::from_memory(buf, buf.get(), size, {mode}, "fuzz");
  if (!f) return;
  const Metadata& m = f->metadata();
  for (const auto& e : m.entries()) {
    (void)m.get_int(e.key);
    (void)m.get_number(e.key);
    (void)m.get<std::string>(e.key);
    (void)m.get<std::vector<std::string>>(e.key);
    (void)e.value.type_name();
    (void)e.value.count();
  }
  for (const TensorInfo& t : f->tensors()) {
    auto view = f->get(t.name);
    if (view && view->numel() > 0) {
      // Touch the first and last byte of the view.
      volatile auto first = static_cast<const uint8_t*>(view->raw())[0];
      volatile auto last = static_cast<const uint8_t*>(view->raw())[view->nbytes() - 1];
      (void)first;
      (void)last;
    }
    (void)f->bytes(t.name);
    (void)f->require(t.name, t.shape, DType::kF32);
  }
  (void)f->verify_all();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // An exactly sized heap copy, so ASan flags any read past the end.
  auto buf = std::shared_ptr<uint8_t[]>(new uint8_t[size ? size : 1]);
  if (size) std::memcpy(buf.get(), data, size);
  exercise(buf, size, Verify::kOnLoad);
  reseal(buf.get(), size);
  exercise(buf, size, Verify::kOff);
  exercise(buf, size, Verify::kLazy);
  return 0;
}
