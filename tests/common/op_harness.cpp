#include "tests/common/op_harness.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "engine/aligned_buffer.hpp"
#include "engine/file_util.hpp"
#include "engine/npy.hpp"
#include "engine/rng.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt::testing {

using kernels::KernelPath;

Tensor case_input(const Shape& shape, uint64_t seed, float scale) {
  Tensor t = Tensor::empty(shape, DType::kF32).value();
  Philox(seed, 0x0b5eedULL).fill_normal(t.data<float>(), static_cast<size_t>(t.numel()));
  float* p = t.data<float>();
  for (int64_t i = 0; i < t.numel(); ++i) {
    p[i] *= scale;
    if (p[i] == 0.0f) p[i] = scale * 1e-3f;  // never zeros
  }
  return t;
}

Tensor tiled_input(const Shape& shape, uint64_t seed, float scale) {
  constexpr int64_t kPeriod = 65521;
  const Tensor base = case_input({kPeriod}, seed, scale);
  Tensor t = Tensor::empty(shape, DType::kF32).value();
  for (int64_t i = 0; i < t.numel(); ++i) t.data<float>()[i] = base.data<float>()[i % kPeriod];
  return t;
}

double element(const Tensor& t, int64_t i) {
  return t.dtype() == DType::kF64 ? t.data<double>()[i] : static_cast<double>(t.data<float>()[i]);
}

double rel_l2_any(const Tensor& a, const Tensor& b) {
  if (a.numel() != b.numel()) return std::numeric_limits<double>::infinity();
  double num = 0, den = 0;
  for (int64_t i = 0; i < a.numel(); ++i) {
    const double x = element(a, i), y = element(b, i);
    num += (x - y) * (x - y);
    den += y * y;
  }
  return den == 0 ? std::sqrt(num) : std::sqrt(num / den);
}

Tensors with_nonfinite(const Tensors& inputs) {
  Tensors v;
  for (const Tensor& t : inputs) v.push_back(t.clone().value());
  if (!v.empty() && v[0].numel() > 0) {
    float* p = v[0].data<float>();
    p[0] = std::numeric_limits<float>::quiet_NaN();
    if (v[0].numel() > 2) p[v[0].numel() / 2] = std::numeric_limits<float>::infinity();
  }
  return v;
}

namespace {

constexpr size_t kGuardBytes = 256;
constexpr uint8_t kGuardByte = 0xA5;

// An output tensor with sentinel bytes on both sides; the body starts
// 64-byte aligned like every other tensor and is pre-filled with NaN.
struct Guarded {
  AlignedBuffer buf;
  Tensor t;
  size_t body = 0;

  static Guarded make(const Shape& shape, DType dtype) {
    Guarded g;
    g.body = static_cast<size_t>(shape.numel()) * dtype_size(dtype);
    g.buf = AlignedBuffer::allocate(g.body + 2 * kGuardBytes).value();
    std::memset(g.buf.data(), kGuardByte, g.buf.size());
    std::byte* body = g.buf.data() + kGuardBytes;
    if (dtype == DType::kF32) {
      const float nan = std::numeric_limits<float>::quiet_NaN();
      for (size_t i = 0; i < g.body / 4; ++i) std::memcpy(body + 4 * i, &nan, 4);
    } else {
      const double nan = std::numeric_limits<double>::quiet_NaN();
      for (size_t i = 0; i < g.body / 8; ++i) std::memcpy(body + 8 * i, &nan, 8);
    }
    g.t = Tensor::borrow(static_cast<void*>(body), shape, dtype);
    return g;
  }
  bool guards_intact() const {
    const std::byte* p = buf.data();
    for (size_t i = 0; i < kGuardBytes; ++i)
      if (p[i] != std::byte{kGuardByte} || p[kGuardBytes + body + i] != std::byte{kGuardByte})
        return false;
    return true;
  }
};

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(3);
  s << std::scientific << v;
  return s.str();
}

Tensors to_f64(std::span<const Tensor> v) {
  Tensors r;
  for (const Tensor& t : v)
    r.push_back(t.defined() && t.numel() >= 0 && t.raw() ? t.to(DType::kF64).value() : Tensor());
  return r;
}

bool is_diff(const OpCase& c, size_t i) {
  return c.differentiable.empty() || c.differentiable[i];
}

struct RunOut {
  std::deque<Guarded> g;
  Tensors t;
  Status st;
  bool guards_ok() const {
    for (const auto& x : g)
      if (!x.guards_intact()) return false;
    return true;
  }
};

RunOut run_forward(const OpCase& c, std::span<const Tensor> in, KernelPath path, DType dtype) {
  RunOut r;
  for (const Shape& s : c.output_shapes) {
    r.g.push_back(Guarded::make(s, dtype));
    r.t.push_back(r.g.back().t);
  }
  r.st = c.forward(in, std::span<Tensor>(r.t), path);
  return r;
}

RunOut run_vjp(const OpCase& c, std::span<const Tensor> in, std::span<const Tensor> out,
               std::span<const Tensor> cot, KernelPath path, DType dtype) {
  RunOut r;
  for (size_t i = 0; i < in.size(); ++i) {
    if (is_diff(c, i)) {
      r.g.push_back(Guarded::make(in[i].shape(), dtype));
      r.t.push_back(r.g.back().t);
    } else {
      r.t.push_back(Tensor());
    }
  }
  r.st = c.vjp(in, out, cot, std::span<Tensor>(r.t), path);
  return r;
}

bool bit_identical(const Tensor& a, const Tensor& b) {
  return a.nbytes() == b.nbytes() && std::memcmp(a.raw(), b.raw(), a.nbytes()) == 0;
}

// 0 finite, 1 NaN, 2 +Inf, 3 -Inf.
int cls(double v) {
  return std::isnan(v) ? 1 : std::isinf(v) ? (v > 0 ? 2 : 3) : 0;
}
int64_t first_class_mismatch(const Tensor& a, const Tensor& b) {
  for (int64_t i = 0; i < a.numel(); ++i)
    if (cls(element(a, i)) != cls(element(b, i))) return i;
  return -1;
}

double dot(const Tensor& a, const Tensor& b) {
  double s = 0;
  for (int64_t i = 0; i < a.numel(); ++i) s += element(a, i) * element(b, i);
  return s;
}

}  // namespace

CaseReport check_op_case(const OpCase& c, const TorchResult* torch) {
  CaseReport rep;
  auto fail = [&](const std::string& m) { rep.failures.push_back(m); };
  std::span<const Tensor> in(c.inputs);
  KernelPath fast[3];
  const int nfast = kernels::available_fast_paths(fast);
  const bool have_torch_out =
      torch && torch->error.empty() && torch->outputs.size() == c.output_shapes.size();
  if (torch && !torch->error.empty()) fail("PyTorch reference failed: " + torch->error);

  // 1+2. forward
  RunOut ref = run_forward(c, in, KernelPath::kReference, DType::kF32);
  if (!ref.st.is_ok()) {
    fail("reference forward failed: " + ref.st.to_string());
    return rep;
  }
  if (!ref.guards_ok()) fail("reference forward wrote outside its outputs (guard bytes changed)");
  for (size_t k = 0; k < ref.t.size(); ++k) {
    if (have_torch_out) {
      const double e = rel_l2_any(ref.t[k], torch->outputs[k]);
      rep.notes.push_back("out" + std::to_string(k) + " ref vs torch " + fmt(e));
      if (!(e <= c.tol))
        fail("output " + std::to_string(k) + ": reference vs PyTorch rel L2 " + fmt(e) + " > " +
             fmt(c.tol));
    }
  }
  for (int p = 0; p < nfast; ++p) {
    const char* pn = kernels::kernel_path_name(fast[p]);
    RunOut f = run_forward(c, in, fast[p], DType::kF32);
    if (!f.st.is_ok()) {
      fail(std::string(pn) + " forward failed: " + f.st.to_string());
      continue;
    }
    if (!f.guards_ok())
      fail(std::string(pn) + " forward wrote outside its outputs (guard bytes changed)");
    RunOut again = run_forward(c, in, fast[p], DType::kF32);
    for (size_t k = 0; k < f.t.size(); ++k) {
      const double e = rel_l2_any(f.t[k], ref.t[k]);
      rep.notes.push_back("out" + std::to_string(k) + " " + pn + " vs ref " + fmt(e));
      if (!(e <= c.tol))
        fail(std::string(pn) + " output " + std::to_string(k) + " vs reference rel L2 " + fmt(e) +
             " > " + fmt(c.tol));
      if (have_torch_out) {
        const double et = rel_l2_any(f.t[k], torch->outputs[k]);
        if (!(et <= c.tol))
          fail(std::string(pn) + " output " + std::to_string(k) + " vs PyTorch rel L2 " + fmt(et) +
               " > " + fmt(c.tol));
      }
      if (again.st.is_ok() && !bit_identical(f.t[k], again.t[k]))
        fail(std::string(pn) + " output " + std::to_string(k) +
             " differs between two identical runs");
    }
  }

  // 3. NaN/Inf agreement
  if (c.check_nonfinite) {
    const Tensors nf_in = with_nonfinite(c.inputs);
    RunOut nref = run_forward(c, nf_in, KernelPath::kReference, DType::kF32);
    if (nref.st.is_ok()) {
      for (int p = 0; p < nfast; ++p) {
        RunOut f = run_forward(c, nf_in, fast[p], DType::kF32);
        if (!f.st.is_ok()) continue;
        for (size_t k = 0; k < f.t.size(); ++k) {
          const int64_t i = first_class_mismatch(f.t[k], nref.t[k]);
          if (i >= 0)
            fail(std::string("NaN/Inf input: ") + kernels::kernel_path_name(fast[p]) + " output " +
                 std::to_string(k) + " element " + std::to_string(i) + " is " +
                 fmt(element(f.t[k], i)) + ", reference " + fmt(element(nref.t[k], i)));
        }
      }
      if (torch && c.torch_nonfinite && torch->nonfinite_outputs.size() == nref.t.size()) {
        for (size_t k = 0; k < nref.t.size(); ++k) {
          const int64_t i = first_class_mismatch(nref.t[k], torch->nonfinite_outputs[k]);
          if (i >= 0)
            fail("NaN/Inf input: reference output " + std::to_string(k) + " element " +
                 std::to_string(i) + " is " + fmt(element(nref.t[k], i)) + ", PyTorch " +
                 fmt(element(torch->nonfinite_outputs[k], i)));
        }
      }
    } else {
      fail("reference forward with NaN/Inf input failed: " + nref.st.to_string());
    }
  }

  // 4. VJP
  if (!c.vjp) return rep;
  Tensors cot;
  for (size_t k = 0; k < c.output_shapes.size(); ++k)
    cot.push_back(case_input(c.output_shapes[k], c.seed * 7919 + 101 + k));
  // f64 reference VJP vs central finite differences of the f64 reference forward.
  const Tensors in64 = to_f64(in), cot64 = to_f64(cot);
  RunOut out64 = run_forward(c, in64, KernelPath::kReference, DType::kF64);
  if (!out64.st.is_ok()) {
    fail("f64 reference forward failed: " + out64.st.to_string());
    return rep;
  }
  RunOut g64 = run_vjp(c, in64, out64.t, cot64, KernelPath::kReference, DType::kF64);
  if (!g64.st.is_ok()) {
    fail("f64 reference VJP failed: " + g64.st.to_string());
    return rep;
  }
  if (!g64.guards_ok()) fail("f64 reference VJP wrote outside its gradients (guard bytes changed)");
  for (size_t j = 0; j < in.size(); ++j) {
    if (!is_diff(c, j)) continue;
    const int64_t n = in64[j].numel();
    const double gnorm = std::sqrt(dot(g64.t[j], g64.t[j]));
    for (int dir = 0; dir < (c.finite_diff ? 2 : 0); ++dir) {
      Tensor v = case_input(in[j].shape(), c.seed * 104729 + 17 * j + dir).to(DType::kF64).value();
      const double h = 1e-6;
      Tensors plus = in64, minus = in64;
      plus[j] = in64[j].clone().value();
      minus[j] = in64[j].clone().value();
      for (int64_t i = 0; i < n; ++i) {
        plus[j].data<double>()[i] += h * v.data<double>()[i];
        minus[j].data<double>()[i] -= h * v.data<double>()[i];
      }
      RunOut fp = run_forward(c, plus, KernelPath::kReference, DType::kF64);
      RunOut fm = run_forward(c, minus, KernelPath::kReference, DType::kF64);
      if (!fp.st.is_ok() || !fm.st.is_ok()) {
        fail("f64 forward failed during finite differences");
        continue;
      }
      double fd = 0;
      for (size_t k = 0; k < cot64.size(); ++k)
        fd += (dot(cot64[k], fp.t[k]) - dot(cot64[k], fm.t[k])) / (2 * h);
      const double an = dot(g64.t[j], v);
      const double e = std::abs(fd - an) / std::max({std::abs(an), gnorm, 1e-300});
      rep.notes.push_back("grad" + std::to_string(j) + " f64 vs FD " + fmt(e));
      if (!(e <= kFiniteDiffTol))
        fail("input " + std::to_string(j) +
             " f64 VJP vs central finite differences: directional derivative " + fmt(an) + " vs " +
             fmt(fd) + " (rel " + fmt(e) + " > " + fmt(kFiniteDiffTol) + ")");
    }
    if (torch && torch->grads.size() == in.size() && torch->grads[j].raw()) {
      const double e = rel_l2_any(g64.t[j], torch->grads[j]);
      if (!(e <= 1e-9))
        fail("input " + std::to_string(j) + " f64 VJP vs torch.autograd rel L2 " + fmt(e) +
             " > 1e-9");
    }
  }
  // f32 VJPs: reference and every fast path vs torch.autograd and each other.
  RunOut g32 = run_vjp(c, in, ref.t, cot, KernelPath::kReference, DType::kF32);
  if (!g32.st.is_ok()) {
    fail("f32 reference VJP failed: " + g32.st.to_string());
    return rep;
  }
  if (!g32.guards_ok()) fail("f32 reference VJP wrote outside its gradients (guard bytes changed)");
  for (size_t j = 0; j < in.size(); ++j) {
    if (!is_diff(c, j) || !torch || torch->grads.size() != in.size() || !torch->grads[j].raw())
      continue;
    const double e = rel_l2_any(g32.t[j], torch->grads[j]);
    rep.notes.push_back("grad" + std::to_string(j) + " ref vs torch " + fmt(e));
    if (!(e <= c.grad_tol))
      fail("input " + std::to_string(j) + " reference VJP vs torch.autograd rel L2 " + fmt(e) +
           " > " + fmt(c.grad_tol));
  }
  for (int p = 0; p < nfast; ++p) {
    const char* pn = kernels::kernel_path_name(fast[p]);
    RunOut g = run_vjp(c, in, ref.t, cot, fast[p], DType::kF32);
    if (!g.st.is_ok()) {
      fail(std::string(pn) + " VJP failed: " + g.st.to_string());
      continue;
    }
    if (!g.guards_ok())
      fail(std::string(pn) + " VJP wrote outside its gradients (guard bytes changed)");
    RunOut again = run_vjp(c, in, ref.t, cot, fast[p], DType::kF32);
    for (size_t j = 0; j < in.size(); ++j) {
      if (!is_diff(c, j)) continue;
      const double e = rel_l2_any(g.t[j], g32.t[j]);
      rep.notes.push_back("grad" + std::to_string(j) + " " + pn + " vs ref " + fmt(e));
      if (!(e <= c.grad_tol))
        fail(std::string(pn) + " VJP input " + std::to_string(j) + " vs reference rel L2 " +
             fmt(e) + " > " + fmt(c.grad_tol));
      if (torch && torch->grads.size() == in.size() && torch->grads[j].raw()) {
        const double et = rel_l2_any(g.t[j], torch->grads[j]);
        if (!(et <= c.grad_tol))
          fail(std::string(pn) + " VJP input " + std::to_string(j) + " vs torch.autograd rel L2 " +
               fmt(et) + " > " + fmt(c.grad_tol));
      }
      if (again.st.is_ok() && !bit_identical(g.t[j], again.t[j]))
        fail(std::string(pn) + " VJP input " + std::to_string(j) +
             " differs between two identical runs");
    }
  }
  return rep;
}

// ---------------------------------------------------------------------------
// Registry, gtest registration and the one-process PyTorch oracle.
namespace {

struct Entry {
  OpCase c;
  const ::testing::TestInfo* info = nullptr;
  TorchResult torch;
  bool torch_ready = false;
};

std::deque<Entry>& registry() {
  static std::deque<Entry> r;
  return r;
}

std::string& oracle_error() {
  static std::string e;
  return e;
}

std::string repro(const Entry& e) {
  const char* cap = std::getenv("GRASPRT_ISA");
  const auto& argv = ::testing::internal::GetArgvs();
  return std::string("repro: ") + (cap ? std::string("GRASPRT_ISA=") + cap + " " : "") +
         (argv.empty() ? "test_kernels" : argv[0]) + " --gtest_filter='Op_" + e.c.op + "." +
         e.c.label + "'";
}

class CaseTest : public ::testing::Test {
 public:
  explicit CaseTest(Entry* e) : e_(e) {}
  void TestBody() override {
    if (!oracle_error().empty()) ADD_FAILURE() << oracle_error();
    const TorchResult* t = e_->torch_ready ? &e_->torch : nullptr;
    if (!t && oracle_error().empty() && std::getenv("GRASPRT_ALLOW_NO_TORCH") == nullptr)
      ADD_FAILURE() << "no PyTorch result for this case";
    const CaseReport rep = check_op_case(e_->c, t);
    std::string notes;
    for (const auto& n : rep.notes) notes += n + "; ";
    RecordProperty("errors", notes);
    for (const auto& f : rep.failures)
      ADD_FAILURE() << "[" << e_->c.op << "/" << e_->c.label << "] " << f;
    if (!rep.failures.empty()) ADD_FAILURE() << repro(*e_) << "  (measured: " << notes << ")";
  }

 private:
  Entry* e_;
};

Tensor read_f64(const std::string& path) {
  Result<Tensor> t = read_npy(path);
  if (!t.is_ok()) return Tensor();
  return t->dtype() == DType::kF64 ? std::move(t).value() : t->to(DType::kF64).value();
}

// FNV-1a over everything that determines a case's PyTorch result.
struct Fnv {
  uint64_t h = 1469598103934665603ull;
  void add(const void* p, size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  void add(const std::string& str) { add(str.data(), str.size() + 1); }
};

// Runs tests/kernels/torch_ref.py ONCE for all registered cases of this
// binary and caches the results in the build tree, keyed by a hash of the
// cases: a direct run of the binary and every per-test process that ctest
// starts share one python process (the first one computes under a file
// lock, the others wait and read). The cache lives in
// <build>/test_tmp/torch_oracle_<hash>/; any change to a case changes the hash.
class TorchOracle : public ::testing::Environment {
 public:
  void SetUp() override {
    std::vector<Entry*> all;
    bool any = false;
    Fnv fnv;
    for (Entry& e : registry()) {
      all.push_back(&e);
      any = any || (e.info && e.info->should_run());
      const OpCase& c = e.c;
      fnv.add(c.op);
      fnv.add(c.label);
      fnv.add(c.attrs.dump());
      for (const Tensor& t : c.inputs) {
        fnv.add(t.shape().to_string());
        fnv.add(t.raw(), t.nbytes());
      }
      for (const Shape& sh : c.output_shapes) fnv.add(sh.to_string());
      const uint64_t flags[4] = {c.seed, c.vjp ? 1u : 0u,
                                 c.check_nonfinite && c.torch_nonfinite ? 1u : 0u,
                                 c.differentiable.size()};
      fnv.add(flags, sizeof flags);
      for (bool d : c.differentiable) fnv.add(&d, 1);
    }
    if (!any) return;
    char hex[17];
    std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(fnv.h));
    const std::filesystem::path root = std::filesystem::path(GRASPRT_BINARY_DIR) / "test_tmp";
    const std::filesystem::path dir = root / (std::string("torch_oracle_") + hex);
    std::filesystem::create_directories(root);
    if (!std::filesystem::exists(dir / "results.json")) {
      const std::string lock_path =
          (root / (std::string("torch_oracle_") + hex + ".lock")).string();
      const int fd = ::open(lock_path.c_str(), O_CREAT | O_RDWR, 0644);
      if (fd >= 0) ::flock(fd, LOCK_EX);
      if (!std::filesystem::exists(dir / "results.json")) compute(all, dir);
      if (fd >= 0) {
        ::flock(fd, LOCK_UN);
        ::close(fd);
      }
      // no torch (and GRASPRT_ALLOW_NO_TORCH=1) leaves no results: cases run without parity
      if (!oracle_error().empty() || !std::filesystem::exists(dir / "results.json")) return;
    }
    std::ifstream rs(dir / "results.json");
    nlohmann::json results = nlohmann::json::parse(rs, nullptr, false);
    if (results.is_discarded()) {
      oracle_error() =
          "cached PyTorch results in " + dir.string() + " are unreadable (delete the folder)";
      return;
    }
    for (const auto& r : results) {
      const size_t i = r["id"].get<size_t>();
      if (i >= all.size() || !all[i]->info || !all[i]->info->should_run()) continue;
      Entry& e = *all[i];
      const std::string p = (dir / ("c" + std::to_string(i) + "_")).string();
      e.torch.error = r.value("error", "");
      for (size_t k = 0; k < e.c.output_shapes.size() && e.torch.error.empty(); ++k)
        e.torch.outputs.push_back(read_f64(p + "out" + std::to_string(k) + ".npy"));
      if (e.c.vjp && e.torch.error.empty())
        for (size_t k = 0; k < e.c.inputs.size(); ++k)
          e.torch.grads.push_back(
              is_diff(e.c, k) ? read_f64(p + "grad" + std::to_string(k) + ".npy") : Tensor());
      if (e.c.check_nonfinite && e.c.torch_nonfinite && e.torch.error.empty())
        for (size_t k = 0; k < e.c.output_shapes.size(); ++k)
          e.torch.nonfinite_outputs.push_back(read_f64(p + "nf" + std::to_string(k) + ".npy"));
      e.torch_ready = true;
    }
  }

 private:
  // Writes every case's inputs + the manifest into `dir` and runs the
  // oracle; torch_ref.py writes results.json last (atomically).
  static void compute(const std::vector<Entry*>& all, const std::filesystem::path& dir) {
    if (!have_torch()) {
      if (std::getenv("GRASPRT_ALLOW_NO_TORCH") == nullptr)
        oracle_error() = "PyTorch is not importable by " GRASPRT_PYTHON
                         " (install python3-torch; GRASPRT_ALLOW_NO_TORCH=1 skips parity)";
      else
        oracle_error().clear();
      return;
    }
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    nlohmann::json manifest = nlohmann::json::array();
    for (size_t i = 0; i < all.size(); ++i) {
      const OpCase& c = all[i]->c;
      const std::string p = (dir / ("c" + std::to_string(i) + "_")).string();
      nlohmann::json j;
      j["id"] = i;
      j["op"] = c.op;
      j["attrs"] = c.attrs;
      j["prefix"] = p;
      nlohmann::json ins = nlohmann::json::array(), rg = nlohmann::json::array();
      for (size_t k = 0; k < c.inputs.size(); ++k) {
        const std::string f = p + "in" + std::to_string(k) + ".npy";
        (void)write_npy(f, c.inputs[k]);
        ins.push_back(f);
        rg.push_back(static_cast<bool>(c.vjp) && is_diff(c, k));
      }
      j["inputs"] = ins;
      j["requires_grad"] = rg;
      nlohmann::json cots = nlohmann::json::array();
      if (c.vjp) {
        for (size_t k = 0; k < c.output_shapes.size(); ++k) {
          const std::string f = p + "cot" + std::to_string(k) + ".npy";
          (void)write_npy(f, case_input(c.output_shapes[k], c.seed * 7919 + 101 + k));
          cots.push_back(f);
        }
      }
      j["cotangents"] = cots;
      if (c.check_nonfinite && c.torch_nonfinite) {
        const Tensors nf = with_nonfinite(c.inputs);
        const std::string f = p + "nfin0.npy";
        (void)write_npy(f, nf[0]);
        j["nonfinite_input0"] = f;
      }
      j["n_outputs"] = c.output_shapes.size();
      manifest.push_back(j);
    }
    const std::string mpath = (dir / "manifest.json").string();
    { std::ofstream(mpath) << manifest.dump(1); }
    std::string out;
    const int rc = run_python("tests/kernels/torch_ref.py", {mpath}, &out);
    if (rc != 0 || !std::filesystem::exists(dir / "results.json"))
      oracle_error() =
          "tests/kernels/torch_ref.py failed (exit " + std::to_string(rc) + "):\n" + out;
  }
};

}  // namespace

bool register_op_cases(const char* table_name, CaseTableFn fn) {
  static const bool env_added = [] {
    ::testing::AddGlobalTestEnvironment(new TorchOracle);
    return true;
  }();
  (void)env_added;
  std::vector<OpCase> cases = fn();
  for (OpCase& c : cases) {
    registry().push_back(Entry{std::move(c)});
    Entry* e = &registry().back();
    const std::string suite = "Op_" + e->c.op;
    e->info =
        ::testing::RegisterTest(suite.c_str(), e->c.label.c_str(), nullptr, nullptr, table_name, 0,
                                [e]() -> ::testing::Test* { return new CaseTest(e); });
  }
  return true;
}

}  // namespace grasprt::testing
