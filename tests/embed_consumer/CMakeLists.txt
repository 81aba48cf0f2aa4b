# A stand-alone project that consumes an installed grasprt the way a robot
# controller would: find_package + the static library + the C API only.
cmake_minimum_required(VERSION 3.25)
project(grasprt_embed_consumer LANGUAGES C CXX)
find_package(grasprt 0.1 REQUIRED)
add_executable(consumer main.c)
# The C program links a C++ static library: link with the C++ driver.
set_target_properties(consumer PROPERTIES LINKER_LANGUAGE CXX)
target_link_libraries(consumer PRIVATE grasprt::grasprt)
