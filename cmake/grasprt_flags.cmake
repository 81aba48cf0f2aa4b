# Compiler flags shared by every grasprt target.
add_library(grasprt_warnings INTERFACE)
target_compile_options(grasprt_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
  -Wno-missing-field-initializers)
# GCC 12 reports -Wrestrict/-Wstringop-overflow false positives inside
# libstdc++'s std::string at -O3 (GCC bugs 105329, 105651).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(grasprt_warnings INTERFACE -Wno-restrict -Wno-stringop-overflow)
endif()
if(GRASPRT_WERROR)
  target_compile_options(grasprt_warnings INTERFACE -Werror)
endif()

# No implicit a*b+c contraction: the native and portable builds, and our
# scalar reference paths and PyTorch's, then round the same way. Fast kernels
# use FMA explicitly through intrinsics.
add_compile_options(-ffp-contract=off)

if(GRASPRT_SANITIZE)
  # UBSan's vptr check instruments every polymorphic access and costs about a
  # quarter of the sanitizer build's compile time; the engine has almost no
  # class hierarchies, so it is the one UBSan check left out. -g1 (line
  # tables only) keeps file:line in every sanitizer report and compiles ~15 %
  # faster than -g (safetensors.cpp: 24 vs 28 s); no report needs locals.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr
    -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=address,undefined -fno-sanitize=vptr)
endif()

# Test and CLI drivers in a sanitizer build: -O0. They are half of that
# build's compile time (gtest, JSON) and little of its run time, which is
# spent in the library (kept at the flavour's -O1). Nothing is lost in
# checking: the sanitizers instrument -O0 code as fully.
function(grasprt_apply_driver_flags target)
  if(GRASPRT_SANITIZE)
    target_compile_options(${target} PRIVATE -O0)
  endif()
endfunction()

# Baseline ISA. Fast kernels for wider ISAs are compiled per function with
# target attributes and chosen once at start-up (kernels/cpu_dispatch), so the
# portable build still reaches AVX-512 where the CPU has it.
function(grasprt_apply_isa_flags target)
  if(GRASPRT_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
  else()
    target_compile_options(${target} PRIVATE -march=x86-64-v2)
  endif()
endfunction()
