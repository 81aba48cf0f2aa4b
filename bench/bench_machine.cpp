// Prints the measured machine ceiling (FMA peak, stream bandwidth) on 1 and 2
// pinned cores, as text and as JSON (--json FILE).
#include <cstdio>
#include <cstring>
#include <string>

#include "bench/common/machine.hpp"
#include "engine/cpu_features.hpp"

int main(int argc, char** argv) {
  using namespace grasprt::bench;
  const MachinePeak& p = machine_peak();
  std::printf("cpu: %s\n", grasprt::cpu_features_string().c_str());
  std::printf("f32 FMA peak (%s): %.1f GFLOP/s on 1 core, %.1f GFLOP/s on 2 cores\n", p.isa.c_str(),
              p.fma_gflops_1core, p.fma_gflops_2core);
  std::printf("stream triad:      %.1f GB/s on 1 core, %.1f GB/s on 2 cores\n", p.stream_gbs_1core,
              p.stream_gbs_2core);
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--json") != 0) continue;
    FILE* f = std::fopen(argv[i + 1], "w");
    if (!f) return 1;
    std::fprintf(f,
                 "{\"isa\": \"%s\", \"fma_gflops_1core\": %.3f, \"fma_gflops_2core\": %.3f, "
                 "\"stream_gbs_1core\": %.3f, \"stream_gbs_2core\": %.3f}\n",
                 p.isa.c_str(), p.fma_gflops_1core, p.fma_gflops_2core, p.stream_gbs_1core,
                 p.stream_gbs_2core);
    std::fclose(f);
  }
  return 0;
}
