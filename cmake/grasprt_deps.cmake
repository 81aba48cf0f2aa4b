# Third-party dependencies, all from Debian packages (scripts/setup.sh).
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs flann)
find_package(assimp REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Threads REQUIRED)

add_library(grasprt_deps INTERFACE)
target_link_libraries(grasprt_deps INTERFACE OpenMP::OpenMP_CXX Eigen3::Eigen
  ${OpenCV_LIBS} assimp::assimp nlohmann_json::nlohmann_json Threads::Threads)
target_include_directories(grasprt_deps SYSTEM INTERFACE ${OpenCV_INCLUDE_DIRS})

if(GRASPRT_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
if(GRASPRT_BUILD_BENCH)
  find_package(benchmark REQUIRED)
endif()
