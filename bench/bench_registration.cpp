// Registration time per step for 2k / 10k / 50k-point clouds (the gripper
// model's surface samples vs a posed, noisy re-sampling of it), pinned to 2
// cores, with Open3D 0.16 (bench/open3d_anchor.py, pinned with taskset to
// the same 2 cores) on the same clouds and parameters in the same run.
// Clouds are used as given (no down-sampling); v = 1.2 x mean spacing.
//
// Counters: *_share = fraction of our time per step; open3d_s = Open3D's
// median end-to-end seconds; speedup = open3d_s / ours; *_cpu_s and
// cpu_speedup compare process CPU seconds (both sides use 2 threads), which
// stays meaningful when other jobs share the cores.
#include <benchmark/benchmark.h>

#include <time.h>
#include <unistd.h>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "engine/npy.hpp"
#include "engine/rng.hpp"
#include "engine/threads.hpp"
#include "models/registration/gripper_model.hpp"
#include "models/registration/pipeline.hpp"
#include "models/registration/surface_sampling.hpp"

namespace {

using namespace grasprt;
using namespace grasprt::registration;

struct Problem {
  PointCloud source, target;
  double voxel;
};

double mesh_area(const TriangleMesh& m) {
  double a = 0;
  for (const auto& f : m.triangles)
    a += 0.5 *
         (m.vertices[f(1)] - m.vertices[f(0)]).cross(m.vertices[f(2)] - m.vertices[f(0)]).norm();
  return a;
}

double process_cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

Problem make_problem(int64_t n) {
  const TriangleMesh mesh = make_gripper_mesh({}).value();
  Problem p;
  p.voxel = 1.2 * std::sqrt(mesh_area(mesh) / static_cast<double>(n));
  p.source = sample_surface(mesh, n, 1).value();
  p.source.normals.clear();
  p.target = sample_surface(mesh, n, 2).value();
  p.target.normals.clear();
  Philox rng(3);
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T.topRightCorner<3, 1>() = Eigen::Vector3d(0.1, -0.05, 0.2);
  for (auto& q : p.target.points)
    q += 0.1 * p.voxel * Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal());
  transform_in_place(p.target, T);
  return p;
}

PipelineParams params_for(const Problem& p) {
  PipelineParams pp;
  pp.voxel_size = p.voxel;
  pp.downsample = false;
  return pp;
}

void save(const std::string& path, const PointCloud& pc) {
  std::vector<double> buf;
  for (const auto& q : pc.points) buf.insert(buf.end(), {q.x(), q.y(), q.z()});
  (void)write_npy(
      path, Tensor::borrow(buf.data(), Shape({static_cast<int64_t>(pc.size()), 3}), DType::kF64));
}

// Open3D's median seconds per step, or empty on failure.
nlohmann::json open3d_anchor(const Problem& p, int reps) {
  char tmpl[] = "/tmp/grasprt_bench_reg_XXXXXX";
  if (!mkdtemp(tmpl)) return {};
  const std::string dir = tmpl;
  save(dir + "/src.npy", p.source);
  save(dir + "/tgt.npy", p.target);
  const PipelineParams pp = params_for(p);
  std::string root = __FILE__;  // <repo>/bench/bench_registration.cpp
  root = root.rfind('/') == std::string::npos ? "." : root.substr(0, root.rfind('/'));
  root = root.rfind('/') == std::string::npos ? "." : root.substr(0, root.rfind('/'));
  if (const char* env = std::getenv("GRASPRT_SOURCE_DIR")) root = env;
  const std::string cmd =
      "cd '" + root +
      "' && env -u OPENBLAS_CORETYPE OMP_NUM_THREADS=" + std::to_string(num_threads()) +
      " taskset -c 0,1 "
      "/usr/bin/python3 bench/open3d_anchor.py " +
      dir + "/src.npy " + dir + "/tgt.npy " + std::to_string(pp.voxel_size) + " " +
      std::to_string(pp.resolved_icp_distance()) + " " + std::to_string(reps) + " 2>/dev/null";
  std::string out;
  if (FILE* f = popen(cmd.c_str(), "r")) {
    char buf[4096];
    while (fgets(buf, sizeof(buf), f)) out += buf;
    pclose(f);
  }
  std::remove((dir + "/src.npy").c_str());
  std::remove((dir + "/tgt.npy").c_str());
  rmdir(dir.c_str());
  try {
    return nlohmann::json::parse(out);
  } catch (...) {
    std::fprintf(stderr, "open3d anchor failed: %s\n", out.c_str());
    return {};
  }
}

void BM_Registration(benchmark::State& state) {
  const int64_t n = state.range(0);
  const Problem p = make_problem(n);
  const PipelineParams pp = params_for(p);
  StepTimes sum;
  double fitness = 0, rmse = 0;
  int runs = 0;
  (void)register_clouds(p.source, p.target, pp);  // warm-up
  double cpu = 0;
  for (auto _ : state) {
    const double c0 = process_cpu_seconds();
    const auto r = register_clouds(p.source, p.target, pp);
    cpu += process_cpu_seconds() - c0;
    if (!r.is_ok()) {
      state.SkipWithError(r.status().to_string().c_str());
      return;
    }
    sum.normals += r->times.normals;
    sum.fpfh += r->times.fpfh;
    sum.ransac += r->times.ransac;
    sum.icp += r->times.icp;
    fitness = r->refined.fitness;
    rmse = r->refined.inlier_rmse;
    ++runs;
  }
  const double total = sum.total();
  state.counters["normals_share"] = sum.normals / total;
  state.counters["fpfh_share"] = sum.fpfh / total;
  state.counters["ransac_share"] = sum.ransac / total;
  state.counters["icp_share"] = sum.icp / total;
  state.counters["ours_s"] = total / runs;
  state.counters["ours_cpu_s"] = cpu / runs;
  state.counters["fitness"] = fitness;
  state.counters["rmse_mm"] = rmse * 1e3;
  if (!std::getenv("GRASPRT_BENCH_NO_OPEN3D")) {
    const nlohmann::json o = open3d_anchor(p, n >= 50000 ? 1 : (n >= 10000 ? 2 : 3));
    if (o.contains("total")) {
      const double ot = o["total"];
      state.counters["open3d_s"] = ot;
      state.counters["open3d_fitness"] = static_cast<double>(o["fitness"]);
      state.counters["speedup"] = ot / (total / runs);
      const double oc = o["cpu_total"];
      state.counters["open3d_cpu_s"] = oc;
      state.counters["cpu_speedup"] = oc / (cpu / runs);
      std::fprintf(stderr,
                   "n=%lld: ours %.4f s (normals %.4f fpfh %.4f ransac %.4f icp %.4f) | Open3D "
                   "%.4f s (normals %.4f "
                   "fpfh %.4f ransac %.4f icp %.4f) | ratio %.2fx | CPU s ours %.4f Open3D %.4f "
                   "ratio %.2fx\n",
                   static_cast<long long>(n), total / runs, sum.normals / runs, sum.fpfh / runs,
                   sum.ransac / runs, sum.icp / runs, ot, static_cast<double>(o["normals"]),
                   static_cast<double>(o["fpfh"]), static_cast<double>(o["ransac"]),
                   static_cast<double>(o["icp"]), ot / (total / runs), cpu / runs, oc,
                   oc / (cpu / runs));
    }
  }
}
BENCHMARK(BM_Registration)
    ->Arg(2000)
    ->Arg(10000)
    ->Arg(50000)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(0.5);

}  // namespace

int main(int argc, char** argv) {
  grasprt::pin_to_cores(2);
  // GRASPRT_BENCH_THREADS=1 compares single-threaded work (Open3D gets the
  // same OMP_NUM_THREADS); the default and the reported targets use 2.
  const char* t = std::getenv("GRASPRT_BENCH_THREADS");
  grasprt::set_num_threads(t ? std::max(1, std::atoi(t)) : 2);
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
