cmake_minimum_required(VERSION 3.25)
project(grasprt VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GRASPRT_NATIVE "Compile for the build machine (-march=native); OFF gives a portable x86-64-v2 build with run-time ISA dispatch" ON)
option(GRASPRT_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(GRASPRT_WERROR "Treat warnings as errors" OFF)
option(GRASPRT_BUILD_TESTS "Build the GoogleTest suites" ON)
option(GRASPRT_BUILD_BENCH "Build the Google Benchmark binaries" ON)
option(GRASPRT_BUILD_TOOLS "Build the grasprt CLI" ON)
option(GRASPRT_BUILD_FUZZ "Build libFuzzer targets (needs clang)" OFF)

include(cmake/grasprt_flags.cmake)
include(cmake/grasprt_deps.cmake)

# One static library: everything in engine/, kernels/, weights/, models/.
file(GLOB_RECURSE GRASPRT_SOURCES CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/engine/*.cpp
  ${PROJECT_SOURCE_DIR}/kernels/*.cpp
  ${PROJECT_SOURCE_DIR}/weights/*.cpp
  ${PROJECT_SOURCE_DIR}/models/*.cpp)
add_library(grasprt STATIC ${GRASPRT_SOURCES})
add_library(grasprt::grasprt ALIAS grasprt)
target_include_directories(grasprt PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:include> $<INSTALL_INTERFACE:include/grasprt>)
target_link_libraries(grasprt PUBLIC grasprt_deps PRIVATE $<BUILD_INTERFACE:grasprt_warnings>)
grasprt_apply_isa_flags(grasprt)

if(GRASPRT_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(GRASPRT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GRASPRT_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(GRASPRT_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

# Install: static library, public headers, and a CMake package so a robot
# controller can `find_package(grasprt)` and link `grasprt::grasprt`.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS grasprt grasprt_deps EXPORT grasprtTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION include/grasprt)
install(FILES engine/grasprt.h DESTINATION include)
install(DIRECTORY engine kernels weights models DESTINATION include/grasprt
  FILES_MATCHING PATTERN "*.hpp" PATTERN "*.h")
install(EXPORT grasprtTargets NAMESPACE grasprt:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/grasprt)
configure_package_config_file(cmake/grasprtConfig.cmake.in
  ${PROJECT_BINARY_DIR}/grasprtConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/grasprt)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/grasprtConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/grasprtConfig.cmake ${PROJECT_BINARY_DIR}/grasprtConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/grasprt)
