// Weights file benchmarks (issue 2 targets: open <= 50 ms for 100 MB without
// tensor verification; CRC32C verification >= 10 GB/s per core).
//
// At start it writes a 100 MB and a 500 MB .grw file (1 MiB f32 tensors plus
// metadata) into a temporary folder, removed at exit. The process is pinned
// to 2 cores. Reported counters:
//   Open/<MB>            mmap + full header check (no tensor CRCs); rss_MB is
//                        the resident-memory growth after open (should be ~0:
//                        nothing is read until used).
//   OpenVerifyOnLoad/<MB>/<threads>  open with Verify::kOnLoad (MAP_POPULATE +
//                        every tensor CRC): GB/s over the tensor bytes.
//   VerifyWarm/<MB>/<threads>  CRC of every tensor of an already-mapped file
//                        (page tables present): the checksum rate itself.
//   Crc32c/<impl>/<KiB>  one core, one buffer: in-cache speed of each path and
//                        DRAM-bound speed for a 256 MiB buffer.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "engine/rng.hpp"
#include "engine/threads.hpp"
#include "weights/crc32c.hpp"
#include "weights/reader.hpp"
#include "weights/writer.hpp"

namespace {

using namespace grasprt;
using namespace grasprt::weights;

std::string g_dir;

std::string file_for(int64_t mb) {
  return g_dir + "/w" + std::to_string(mb) + ".grw";
}

void write_bench_file(int64_t mb) {
  const size_t tensor_bytes = size_t{1} << 20;
  std::vector<float> data(tensor_bytes / 4);
  Philox(7).fill_uniform(data.data(), data.size(), -1.0f, 1.0f);
  Writer w;
  w.set_metadata("bench.size_mb", mb);
  w.set_metadata("tokenizer.vocab",
                 std::vector<std::string>(49408, "token</w>"));  // CLIP-sized vocab
  // Distinct names and shared bytes: the reader cannot tell.
  const int64_t n = mb * 1000 * 1000 / static_cast<int64_t>(tensor_bytes);
  for (int64_t i = 0; i < n; ++i) {
    if (!w.add_tensor("block." + std::to_string(i) + ".weight", FileDType::kF32, {512, 512},
                      data.data(), tensor_bytes)) {
      std::abort();
    }
  }
  if (!w.write(file_for(mb))) std::abort();
}

uint64_t tensor_bytes(const WeightsFile& f) {
  uint64_t b = 0;
  for (const auto& t : f.tensors()) b += t.byte_length;
  return b;
}

double rss_mb() {
  std::ifstream statm("/proc/self/statm");
  long pages = 0, resident = 0;
  statm >> pages >> resident;
  return static_cast<double>(resident) * static_cast<double>(::sysconf(_SC_PAGESIZE)) / (1 << 20);
}

void BM_Open(benchmark::State& state) {
  const std::string path = file_for(state.range(0));
  double rss_delta = 0;
  for (auto _ : state) {
    const double before = rss_mb();
    auto f = WeightsFile::open(path, {Verify::kLazy});
    if (!f) state.SkipWithError(f.status().to_string().c_str());
    rss_delta = rss_mb() - before;
    benchmark::DoNotOptimize(f);
  }
  state.counters["rss_MB"] = rss_delta;
}
BENCHMARK(BM_Open)->Arg(100)->Arg(500)->Unit(benchmark::kMillisecond)->MinTime(0.5)->UseRealTime();

void BM_OpenVerifyOnLoad(benchmark::State& state) {
  const std::string path = file_for(state.range(0));
  set_num_threads(static_cast<int>(state.range(1)));
  uint64_t bytes = 0;
  for (auto _ : state) {
    auto f = WeightsFile::open(path, {Verify::kOnLoad});
    if (!f) state.SkipWithError(f.status().to_string().c_str());
    bytes = tensor_bytes(*f);
  }
  state.counters["GB/s"] = benchmark::Counter(
      static_cast<double>(bytes) * 1e-9 * static_cast<double>(state.iterations()),
      benchmark::Counter::kIsRate);
}
BENCHMARK(BM_OpenVerifyOnLoad)
    ->Args({100, 1})
    ->Args({100, 2})
    ->Args({500, 2})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5)
    ->UseRealTime();

void BM_VerifyWarm(benchmark::State& state) {
  auto f =
      WeightsFile::open(file_for(state.range(0)), {Verify::kOnLoad}).value();  // maps every page
  const int threads = static_cast<int>(state.range(1));
  const auto& ts = f.tensors();
  uint64_t bytes = tensor_bytes(f);
  for (auto _ : state) {
    // The uncached work of verify_all: one CRC per tensor, static split.
    std::vector<uint32_t> crc(ts.size());
    set_num_threads(threads);
    parallel_for(static_cast<int64_t>(ts.size()), [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        auto raw = f.bytes(ts[static_cast<size_t>(i)].name).value();
        crc[static_cast<size_t>(i)] = crc32c(raw.data(), raw.size());
      }
    });
    for (size_t i = 0; i < ts.size(); ++i)
      if (crc[i] != ts[i].crc32c) state.SkipWithError("crc mismatch");
  }
  state.counters["GB/s"] = benchmark::Counter(
      static_cast<double>(bytes) * 1e-9 * static_cast<double>(state.iterations()),
      benchmark::Counter::kIsRate);
  state.counters["GB/s/core"] = benchmark::Counter(
      static_cast<double>(bytes) * 1e-9 * static_cast<double>(state.iterations()) / threads,
      benchmark::Counter::kIsRate);
}
BENCHMARK(BM_VerifyWarm)
    ->Args({100, 1})
    ->Args({100, 2})
    ->Args({500, 2})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5)
    ->UseRealTime();

template <uint32_t (*Fn)(uint32_t, const void*, size_t)>
void BM_Crc32c(benchmark::State& state) {
  std::vector<unsigned char> buf(static_cast<size_t>(state.range(0)) << 10);
  for (size_t i = 0; i < buf.size(); ++i) buf[i] = static_cast<unsigned char>(i * 31);
  for (auto _ : state) benchmark::DoNotOptimize(Fn(0, buf.data(), buf.size()));
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) *
                          static_cast<int64_t>(buf.size()));
}
BENCHMARK_TEMPLATE(BM_Crc32c, crc32c_extend_sse42)
    ->Name("Crc32c/sse4.2x3")
    ->Arg(64)
    ->Arg(256 << 10)
    ->MinTime(0.3);
BENCHMARK_TEMPLATE(BM_Crc32c, crc32c_extend_portable)
    ->Name("Crc32c/portable")
    ->Arg(64)
    ->MinTime(0.3);

}  // namespace

int main(int argc, char** argv) {
  if (!pin_to_cores(2)) std::fprintf(stderr, "bench_weights: could not pin to 2 cores\n");
  g_dir = (std::filesystem::temp_directory_path() /
           ("grasprt_bench_weights." + std::to_string(::getpid())))
              .string();
  std::filesystem::create_directories(g_dir);
  write_bench_file(100);
  write_bench_file(500);
  std::printf("crc32c implementation: %s\n", crc32c_implementation());
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::filesystem::remove_all(g_dir);
  return 0;
}
