# One GoogleTest executable per sub-folder (tests/<area>/test_*.cpp), all
# registered with CTest. tests/common holds the shared harness helpers.
find_program(GRASPRT_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT GRASPRT_PYTHON)
  set(GRASPRT_PYTHON /usr/bin/python3)
endif()

file(GLOB GRASPRT_TEST_COMMON CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/common/*.cpp)
add_library(grasprt_test_common STATIC ${GRASPRT_TEST_COMMON})
target_link_libraries(grasprt_test_common PUBLIC grasprt GTest::gtest PRIVATE grasprt_warnings)
grasprt_apply_driver_flags(grasprt_test_common)
target_compile_definitions(grasprt_test_common PUBLIC
  GRASPRT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  GRASPRT_BINARY_DIR="${PROJECT_BINARY_DIR}"
  GRASPRT_PYTHON="${GRASPRT_PYTHON}"
  GRASPRT_CLI="$<TARGET_FILE:grasprt_cli>")

file(GLOB GRASPRT_TEST_AREAS LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(area_dir ${GRASPRT_TEST_AREAS})
  get_filename_component(area ${area_dir} NAME)
  if(NOT IS_DIRECTORY ${area_dir} OR area STREQUAL "common" OR area STREQUAL "fuzz")
    continue()
  endif()
  file(GLOB area_sources CONFIGURE_DEPENDS ${area_dir}/test_*.cpp)
  if(NOT area_sources)
    continue()
  endif()
  add_executable(test_${area} ${area_sources})
  target_link_libraries(test_${area} PRIVATE grasprt_test_common GTest::gtest_main grasprt_warnings)
  grasprt_apply_isa_flags(test_${area})
  grasprt_apply_driver_flags(test_${area})
  if(GRASPRT_BUILD_TOOLS)
    add_dependencies(test_${area} grasprt_cli)
  endif()
  # One CTest test per binary, not per case: the PyTorch oracles run once per
  # binary (one python process for all cases), which per-case discovery would
  # repeat hundreds of times. The gtest output names every failing case.
  add_test(NAME test_${area} COMMAND test_${area} WORKING_DIRECTORY ${PROJECT_BINARY_DIR})
  set_tests_properties(test_${area} PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2" TIMEOUT 1200)
endforeach()

# Embedding: install + find_package(grasprt) + link from a C program. Skipped
# in sanitizer builds (the consumer would need the sanitizer runtime).
if(NOT GRASPRT_SANITIZE)
  add_test(NAME Embed.InstalledStaticLibraryLinksFromC
    COMMAND ${CMAKE_COMMAND} -DBUILD=${PROJECT_BINARY_DIR} -DSRC=${CMAKE_CURRENT_SOURCE_DIR}/embed_consumer
      -DWORK=${PROJECT_BINARY_DIR}/embed_consumer -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_consumer/run.cmake)
endif()
