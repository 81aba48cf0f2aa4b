# One Google Benchmark executable per bench/bench_*.cpp; bench/common holds
# pinning, peak-ceiling and reporting helpers shared by all of them.
file(GLOB GRASPRT_BENCH_COMMON CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/common/*.cpp)
add_library(grasprt_bench_common STATIC ${GRASPRT_BENCH_COMMON})
target_link_libraries(grasprt_bench_common PUBLIC grasprt benchmark::benchmark PRIVATE grasprt_warnings)
grasprt_apply_isa_flags(grasprt_bench_common)

file(GLOB GRASPRT_BENCHES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${GRASPRT_BENCHES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  target_link_libraries(${name} PRIVATE grasprt_bench_common grasprt_warnings)
  grasprt_apply_isa_flags(${name})
endforeach()
