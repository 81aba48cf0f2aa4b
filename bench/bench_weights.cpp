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
//   FreshVerify/<way>    one core, page-cache-hot 100 MB file: map (or read) it
//                        afresh and CRC every tensor, per way of getting the
//                        bytes: populate = mmap(MAP_POPULATE) (what
//                        Verify::kOnLoad does), fault = plain mmap (page faults
//                        with the kernel's fault-around), willneed = mmap +
//                        madvise(MADV_WILLNEED), hugepage = mmap +
//                        madvise(MADV_HUGEPAGE), pread = pread into one reused
//                        1 MiB buffer (no mapping at all).
//   Crc32c/<impl>/<KiB>  one core, one buffer: in-cache speed of each path and
//                        DRAM-bound speed for a 256 MiB buffer.
// Every GB/s counter has a pct_stream twin: % of the measured stream
// bandwidth of the cores used (bench/common/machine.hpp).
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "bench/common/machine.hpp"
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

// GB/s, GB/s/core and pct_stream (of the stream bandwidth of `cores` cores)
// from the elapsed real time, known once the loop is done.
void set_gbs_counters(benchmark::State& state, uint64_t bytes_per_iter, int cores) {
  const double gb =
      static_cast<double>(bytes_per_iter) * 1e-9 * static_cast<double>(state.iterations());
  state.counters["GB/s"] = benchmark::Counter(gb, benchmark::Counter::kIsRate);
  state.counters["GB/s/core"] = benchmark::Counter(gb / cores, benchmark::Counter::kIsRate);
  // pct_stream = 100 * rate / stream: a rate counter scaled by the ceiling
  // (percent_of_stream(1, cores) is 100 / stream).
  state.counters["pct_stream"] =
      benchmark::Counter(gb * bench::percent_of_stream(1.0, cores), benchmark::Counter::kIsRate);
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
  set_gbs_counters(state, bytes, static_cast<int>(state.range(1)));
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
  set_gbs_counters(state, bytes, threads);
}
BENCHMARK(BM_VerifyWarm)
    ->Args({100, 1})
    ->Args({100, 2})
    ->Args({500, 2})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5)
    ->UseRealTime();

enum class Way { kPopulate, kFault, kWillNeed, kHugePage, kPread };

// CRCs every tensor of `info` reading the file at `path` the given way;
// returns the number of mismatches.
int fresh_verify(const std::string& path, uint64_t file_size, const std::vector<TensorInfo>& info,
                 Way way, std::vector<std::byte>* buf) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) std::abort();
  int bad = 0;
  if (way == Way::kPread) {
    for (const TensorInfo& t : info) {
      uint32_t crc = 0;
      for (uint64_t done = 0; done < t.byte_length;) {
        const size_t n = static_cast<size_t>(std::min<uint64_t>(buf->size(), t.byte_length - done));
        if (::pread(fd, buf->data(), n, static_cast<off_t>(t.offset + done)) !=
            static_cast<ssize_t>(n)) {
          std::abort();
        }
        crc = crc32c_extend(crc, buf->data(), n);
        done += n;
      }
      bad += crc != t.crc32c;
    }
  } else {
    const int flags = MAP_SHARED | (way == Way::kPopulate ? MAP_POPULATE : 0);
    void* p = ::mmap(nullptr, file_size, PROT_READ, flags, fd, 0);
    if (p == MAP_FAILED) std::abort();
    if (way == Way::kWillNeed) ::madvise(p, file_size, MADV_WILLNEED);
    if (way == Way::kHugePage) ::madvise(p, file_size, MADV_HUGEPAGE);
    const auto* base = static_cast<const std::byte*>(p);
    for (const TensorInfo& t : info) bad += crc32c(base + t.offset, t.byte_length) != t.crc32c;
    ::munmap(p, file_size);
  }
  ::close(fd);
  return bad;
}

void BM_FreshVerify(benchmark::State& state, Way way) {
  const std::string path = file_for(100);
  const WeightsFile f = WeightsFile::open(path, {Verify::kOff}).value();
  std::vector<std::byte> buf(size_t{1} << 20);
  set_num_threads(1);
  for (auto _ : state) {
    if (fresh_verify(path, f.file_size(), f.tensors(), way, &buf) != 0) {
      state.SkipWithError("crc mismatch");
    }
  }
  set_gbs_counters(state, tensor_bytes(f), 1);
}
BENCHMARK_CAPTURE(BM_FreshVerify, populate, Way::kPopulate)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_FreshVerify, fault, Way::kFault)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_FreshVerify, willneed, Way::kWillNeed)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_FreshVerify, hugepage, Way::kHugePage)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_FreshVerify, pread, Way::kPread)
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
  bench::pin_benchmark_process();
  g_dir = (std::filesystem::temp_directory_path() /
           ("grasprt_bench_weights." + std::to_string(::getpid())))
              .string();
  std::filesystem::create_directories(g_dir);
  write_bench_file(100);
  write_bench_file(500);
  std::printf("crc32c implementation: %s\n", crc32c_implementation());
  const bench::MachinePeak& peak = bench::machine_peak();
  std::printf("stream (triad): %.1f GB/s on 1 core, %.1f GB/s on 2 cores\n", peak.stream_gbs_1core,
              peak.stream_gbs_2core);
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::filesystem::remove_all(g_dir);
  return 0;
}
