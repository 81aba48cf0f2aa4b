// One test per malformed-file class (docs/weights-format.md sections 3-6),
// each expecting its specific error code and message.
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "tests/weights/grw_bytes.hpp"
#include "weights/reader.hpp"
#include "weights/writer.hpp"

namespace grasprt::weights {
namespace {

using testing::Bytes;
using testing::get_at;
using testing::put_at;
using testing::reseal_header;
using testing::tensor_fields;

// Three tensors (the middle one 20 bytes, so padding follows it) and metadata.
Bytes valid_file() {
  static const std::vector<float> a(16, 1.0f), b(5, 2.0f), c(8, 3.0f);
  Writer w;
  w.set_metadata("name", std::string("sample"));
  w.set_metadata("flag", true);
  w.set_metadata("dims", std::vector<int64_t>{1, 2, 3});
  EXPECT_TRUE(w.add_tensor("a", FileDType::kF32, {4, 4}, a.data(), 64).is_ok());
  EXPECT_TRUE(w.add_tensor("b", FileDType::kF32, {5}, b.data(), 20).is_ok());
  EXPECT_TRUE(w.add_tensor("c", FileDType::kF32, {2, 4}, c.data(), 32).is_ok());
  return w.to_bytes().value();
}

Status open_status(const Bytes& b, Verify v = Verify::kOff) {
  auto owner = std::make_shared<Bytes>(b);
  return WeightsFile::from_memory(owner, owner->data(), owner->size(), {v}, "f.grw").status();
}

// Expects `code` and a message containing `text`.
void expect_error(const Bytes& b, ErrorCode code, const std::string& text,
                  Verify v = Verify::kOff) {
  const Status s = open_status(b, v);
  EXPECT_EQ(s.code(), code) << s.to_string();
  EXPECT_NE(s.message().find(text), std::string::npos) << "message: " << s.message();
  EXPECT_EQ(s.message().rfind("'f.grw': ", 0), 0u) << "message must start with the source";
}

TEST(WeightsMalformed, ValidBaselineOpens) {
  EXPECT_TRUE(open_status(valid_file(), Verify::kOnLoad).is_ok());
}

TEST(WeightsMalformed, TruncatedHeader) {
  Bytes b = valid_file();
  for (size_t n : {0u, 1u, 8u, 63u}) {
    Bytes cut = b;
    cut.resize(n);
    expect_error(cut, ErrorCode::kCorruptFile,
                 "truncated header: file is " + std::to_string(n) + " bytes");
  }
  // header_bytes larger than the (consistent) file: only the header is cut.
  Bytes big = b;
  put_at<uint64_t>(&big, preamble::kHeaderBytes, b.size() + 64);
  expect_error(big, ErrorCode::kCorruptFile, "truncated header: header_bytes");
}

TEST(WeightsMalformed, TruncatedFile) {
  Bytes b = valid_file();
  b.pop_back();
  expect_error(b, ErrorCode::kCorruptFile, "truncated file: it is");
}

TEST(WeightsMalformed, TrailingBytes) {
  Bytes b = valid_file();
  b.push_back(std::byte{0});
  expect_error(b, ErrorCode::kCorruptFile, "(trailing bytes)");
}

TEST(WeightsMalformed, WrongMagic) {
  Bytes b = valid_file();
  b[1] = std::byte{'X'};
  expect_error(b, ErrorCode::kCorruptFile, "not a grasprt weights file");
  Bytes st(100, std::byte{' '});  // e.g. a safetensors file
  expect_error(st, ErrorCode::kCorruptFile, "bad magic");
}

TEST(WeightsMalformed, NewerMajorVersion) {
  Bytes b = valid_file();
  put_at<uint16_t>(&b, preamble::kMajor, 2);
  expect_error(b, ErrorCode::kUnsupported, "major version 2 is newer than this reader's 1");
}

TEST(WeightsMalformed, OtherEndianness) {
  Bytes b = valid_file();
  put_at<uint8_t>(&b, preamble::kEndianness, 2);
  expect_error(b, ErrorCode::kUnsupported, "endianness byte 2");
}

TEST(WeightsMalformed, HeaderCrcMismatch) {
  Bytes b = valid_file();
  b[70] ^= std::byte{1};  // inside the metadata section
  expect_error(b, ErrorCode::kChecksumMismatch, "header checksum mismatch");
}

TEST(WeightsMalformed, TensorCrcMismatch) {
  Bytes b = valid_file();
  const auto off = get_at<uint64_t>(b, tensor_fields(b, 2).offset);
  b[off + 3] ^= std::byte{0x80};
  expect_error(b, ErrorCode::kChecksumMismatch, "tensor 'c' checksum mismatch", Verify::kOnLoad);
  EXPECT_TRUE(open_status(b, Verify::kOff).is_ok()) << "tensor CRCs are not checked when off";
}

TEST(WeightsMalformed, TensorPastEndOfFile) {
  Bytes b = valid_file();
  const auto f = tensor_fields(b, 2);
  put_at<uint64_t>(&b, f.offset, get_at<uint64_t>(b, f.offset) + 64);
  reseal_header(&b);
  expect_error(b, ErrorCode::kCorruptFile, "tensor 'c': bytes [");
  expect_error(b, ErrorCode::kCorruptFile, "extend past the end of the file");
  // A byte length that wraps uint64 is caught by the checked add.
  Bytes w = valid_file();
  put_at<uint64_t>(&w, tensor_fields(w, 1).byte_length, ~uint64_t{0} - 10);
  reseal_header(&w);
  expect_error(w, ErrorCode::kCorruptFile, "extend past the end of the file");
}

TEST(WeightsMalformed, OverlappingTensors) {
  Bytes b = valid_file();
  const auto off_a = get_at<uint64_t>(b, tensor_fields(b, 0).offset);
  put_at<uint64_t>(&b, tensor_fields(b, 1).offset, off_a);
  reseal_header(&b);
  expect_error(b, ErrorCode::kCorruptFile,
               "tensor 'b': offset " + std::to_string(off_a) + " overlaps");
  // A tensor that starts inside the header.
  Bytes h = valid_file();
  put_at<uint64_t>(&h, tensor_fields(h, 0).offset, 64);
  reseal_header(&h);
  expect_error(h, ErrorCode::kCorruptFile, "overlaps the previous tensor or the header");
}

TEST(WeightsMalformed, GapBetweenTensors) {
  Bytes b = valid_file();
  const auto f = tensor_fields(b, 1);
  put_at<uint64_t>(&b, f.offset, get_at<uint64_t>(b, f.offset) + 64);
  reseal_header(&b);
  expect_error(b, ErrorCode::kCorruptFile, "padding must be minimal");
}

TEST(WeightsMalformed, MisalignedOffset) {
  Bytes b = valid_file();
  const auto f = tensor_fields(b, 1);
  put_at<uint64_t>(&b, f.offset, get_at<uint64_t>(b, f.offset) + 8);
  reseal_header(&b);
  expect_error(b, ErrorCode::kCorruptFile, "is not a multiple of 64");
}

TEST(WeightsMalformed, AbsurdCounts) {
  Bytes b = valid_file();
  put_at<uint32_t>(&b, preamble::kTensorCount, 0xffffffffu);
  reseal_header(&b);
  expect_error(b, ErrorCode::kOutOfRange, "tensor_count 4294967295 exceeds the limit 1048576");
  Bytes m = valid_file();
  put_at<uint32_t>(&m, preamble::kMetadataCount, 70000);
  reseal_header(&m);
  expect_error(m, ErrorCode::kOutOfRange, "metadata_count 70000 exceeds the limit 65536");
  // Within the bound but far more than the section can hold: refused before
  // anything is reserved.
  Bytes t = valid_file();
  put_at<uint32_t>(&t, preamble::kTensorCount, 1000000);
  reseal_header(&t);
  expect_error(t, ErrorCode::kCorruptFile, "tensor_count 1000000 cannot fit in the");
  Bytes h = valid_file();
  put_at<uint64_t>(&h, preamble::kHeaderBytes, uint64_t{1} << 40);
  expect_error(h, ErrorCode::kOutOfRange, "header_bytes 1099511627776 exceeds the limit");
  // An array count above the bound, and one that cannot fit.
  Bytes a = valid_file();
  const size_t dims_entry = 64 + (2 + 4 + 1 + 8 + 6) + (2 + 4 + 1 + 8 + 1);
  const size_t count_at = dims_entry + 2 + 4 + 1 + 8 + 1;
  put_at<uint64_t>(&a, count_at, uint64_t{1} << 40);
  reseal_header(&a);
  expect_error(a, ErrorCode::kOutOfRange, "metadata 'dims': array count 1099511627776 exceeds");
  put_at<uint64_t>(&a, count_at, 1000);
  reseal_header(&a);
  expect_error(a, ErrorCode::kCorruptFile, "value_bytes 33 != 9 + 1000 x 8");
  // value_bytes larger than the section.
  Bytes v = valid_file();
  put_at<uint64_t>(&v, 64 + 2 + 4 + 1, ~uint64_t{0});
  reseal_header(&v);
  expect_error(v, ErrorCode::kCorruptFile, "value of metadata 'name' at byte");
}

TEST(WeightsMalformed, OverLongNames) {
  Bytes b = valid_file();
  put_at<uint16_t>(&b, tensor_fields(b, 0).name_len, 513);
  reseal_header(&b);
  expect_error(b, ErrorCode::kOutOfRange, "name of 513 bytes exceeds the limit 512");
  Bytes k = valid_file();
  put_at<uint16_t>(&k, 64, 300);
  reseal_header(&k);
  expect_error(k, ErrorCode::kOutOfRange, "key of 300 bytes exceeds the limit 255");
  Bytes z = valid_file();
  put_at<uint16_t>(&z, tensor_fields(z, 0).name_len, 0);
  reseal_header(&z);
  expect_error(z, ErrorCode::kCorruptFile, "empty name");
}

TEST(WeightsMalformed, DimsWhoseProductOverflows) {
  Bytes b = valid_file();
  const auto f = tensor_fields(b, 0);  // a: rank 2
  put_at<uint64_t>(&b, f.dims, uint64_t{1} << 40);
  put_at<uint64_t>(&b, f.dims + 8, uint64_t{1} << 40);
  reseal_header(&b);
  expect_error(b, ErrorCode::kOutOfRange, "tensor 'a': element count of");
  Bytes d = valid_file();
  put_at<uint64_t>(&d, f.dims, ~uint64_t{0});
  reseal_header(&d);
  expect_error(d, ErrorCode::kOutOfRange, "exceeds the limit 2^62");
  Bytes r = valid_file();
  put_at<uint8_t>(&r, f.rank, 9);
  reseal_header(&r);
  expect_error(r, ErrorCode::kOutOfRange, "rank 9 exceeds the limit 8");
  // Consistent numel but byte_length disagrees with dtype x shape.
  Bytes l = valid_file();
  put_at<uint64_t>(&l, f.dims, 2);
  reseal_header(&l);
  expect_error(l, ErrorCode::kCorruptFile, "byte_length 64 but f32[2, 4] needs 32");
}

TEST(WeightsMalformed, BadMetadataType) {
  Bytes b = valid_file();
  const size_t type_at = 64 + 2 + 4;  // entry 0 "name"
  put_at<uint8_t>(&b, type_at, 0);
  reseal_header(&b);
  expect_error(b, ErrorCode::kCorruptFile, "metadata 'name' (value at byte");
  expect_error(b, ErrorCode::kCorruptFile, "unknown value type 0");
  put_at<uint8_t>(&b, type_at, 200);
  reseal_header(&b);
  expect_error(b, ErrorCode::kCorruptFile, "unknown value type 200");
  // A string declared as f64 (wrong size for the type).
  put_at<uint8_t>(&b, type_at, static_cast<uint8_t>(MetaType::kF64));
  reseal_header(&b);
  expect_error(b, ErrorCode::kCorruptFile, "f64 needs value_bytes 8, found 6");
  // Bool other than 0/1.
  Bytes t = valid_file();
  const size_t flag_value = 64 + (2 + 4 + 1 + 8 + 6) + 2 + 4 + 1 + 8;
  put_at<uint8_t>(&t, flag_value, 2);
  reseal_header(&t);
  expect_error(t, ErrorCode::kCorruptFile, "bool value 2 is not 0 or 1");
  // Invalid UTF-8 in a string.
  Bytes u = valid_file();
  put_at<uint8_t>(&u, 64 + 2 + 4 + 1 + 8, 0xff);
  reseal_header(&u);
  expect_error(u, ErrorCode::kCorruptFile, "string is not valid UTF-8");
  // Unknown dtype in a same-minor file.
  Bytes d = valid_file();
  put_at<uint16_t>(&d, tensor_fields(d, 1).dtype, 99);
  reseal_header(&d);
  expect_error(d, ErrorCode::kCorruptFile, "tensor 'b': unknown dtype 99");
  // Duplicate key / name.
  Bytes k = valid_file();
  std::memcpy(k.data() + 64 + 2 + (2 + 4 + 1 + 8 + 6), "name", 4);
  reseal_header(&k);
  expect_error(k, ErrorCode::kCorruptFile, "duplicate metadata key 'name'");
  Bytes n = valid_file();
  put_at<uint8_t>(&n, tensor_fields(n, 1).name, 'a');
  reseal_header(&n);
  expect_error(n, ErrorCode::kCorruptFile, "duplicate tensor name 'a'");
}

TEST(WeightsMalformed, NonZeroPadding) {
  Bytes b = valid_file();
  // After tensor b (20 bytes) come 44 padding bytes before c.
  const auto f = tensor_fields(b, 1);
  const auto end_b = get_at<uint64_t>(b, f.offset) + 20;
  b[end_b + 5] = std::byte{0x42};
  expect_error(b, ErrorCode::kCorruptFile,
               "non-zero padding byte at " + std::to_string(end_b + 5) + " before tensor 'c'");
  // Padding between the header and the first tensor.
  Bytes h = valid_file();
  const auto header_bytes = get_at<uint64_t>(h, preamble::kHeaderBytes);
  ASSERT_NE(header_bytes % 64, 0u);
  h[header_bytes] = std::byte{1};
  expect_error(h, ErrorCode::kCorruptFile, "before tensor 'a'");
  // Reserved preamble bytes and flags.
  Bytes r = valid_file();
  put_at<uint8_t>(&r, 13, 1);
  expect_error(r, ErrorCode::kCorruptFile, "reserved byte 13 is not zero");
  Bytes fl = valid_file();
  put_at<uint32_t>(&fl, preamble::kFlags, 1);
  expect_error(fl, ErrorCode::kCorruptFile, "flags at byte 56 must be zero");
}

TEST(WeightsMalformed, SectionsOutOfOrder) {
  Bytes b = valid_file();
  put_at<uint64_t>(&b, preamble::kTableOffset, get_at<uint64_t>(b, preamble::kHeaderBytes) + 1);
  reseal_header(&b);
  expect_error(b, ErrorCode::kCorruptFile, "sections out of order");
  Bytes m = valid_file();
  put_at<uint64_t>(&m, preamble::kMetadataOffset, 128);
  reseal_header(&m);
  expect_error(m, ErrorCode::kCorruptFile, "metadata_offset 128 must be 64");
}

TEST(WeightsMalformed, MissingFileIsNotFound) {
  auto f = WeightsFile::open("/nonexistent/x.grw");
  EXPECT_EQ(f.status().code(), ErrorCode::kNotFound);
  auto d = WeightsFile::open("/tmp");
  EXPECT_EQ(d.status().code(), ErrorCode::kIo);
}

}  // namespace
}  // namespace grasprt::weights
