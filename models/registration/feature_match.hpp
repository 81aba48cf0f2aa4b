// Exact nearest neighbours between two FPFH feature sets (33-D, squared
// Euclidean), both directions from one pass over the distance matrix
// |s|^2 + |t|^2 - 2 s.t in float. A kd-tree in 33-D visits most of its leaves
// for these features; the blocked product is several times faster.
//
// Ties go to the lower index. Every matrix element is computed the same way
// for any thread count (the partition only decides who computes it), so the
// result is deterministic. Two paths: an AVX-512 register-blocked kernel and
// a portable one (GRASPRT_ISA=avx2|scalar selects it); they can differ on
// float near-ties only.
#pragma once

#include <vector>

#include "models/registration/fpfh.hpp"

namespace grasprt::registration {

// s2t[i] = nearest target of source i; if t2s is non-null, t2s[j] = nearest
// source of target j. -1 only for an empty other side.
void nearest_features(const FpfhFeatures& source, const FpfhFeatures& target, std::vector<int>* s2t,
                      std::vector<int>* t2s);

// The portable path (tests compare the two).
void nearest_features_portable(const FpfhFeatures& source, const FpfhFeatures& target,
                               std::vector<int>* s2t, std::vector<int>* t2s);

}  // namespace grasprt::registration
