// Which implementation of an op runs: the plain reference path or a fast
// ISA variant. Every op takes a KernelPath; kBest picks the widest ISA the CPU
// has (cpu_features().best, capped by GRASPRT_ISA) unless GRASPRT_REFERENCE=1
// is set in the environment (read once), which forces the reference path.
//
// Reference paths also accept f64 tensors (gradient checks by finite
// differences run in f64); fast paths are f32 only.
#pragma once

#include "engine/cpu_features.hpp"
#include "engine/status.hpp"

namespace grasprt::kernels {

enum class KernelPath { kBest, kReference, kScalar, kAvx2, kAvx512 };

const char* kernel_path_name(KernelPath path);

// The concrete path to run for `requested`: never kBest. Asking for an ISA
// the CPU lacks (or GRASPRT_ISA forbids) fails with kUnsupported.
Result<KernelPath> resolve_path(KernelPath requested);

// True when GRASPRT_REFERENCE=1 was set at start-up.
bool reference_forced();

// Fast paths usable on this machine, narrowest first (kScalar is always
// there; kAvx2 / kAvx512 when cpu_features().best allows them).
int available_fast_paths(KernelPath out[3]);

}  // namespace grasprt::kernels
