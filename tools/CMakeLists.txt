# The `grasprt` command-line tool: one file per sub-command under cli/.
file(GLOB GRASPRT_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
add_executable(grasprt_cli ${GRASPRT_CLI_SOURCES})
set_target_properties(grasprt_cli PROPERTIES OUTPUT_NAME grasprt RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
target_link_libraries(grasprt_cli PRIVATE grasprt grasprt_warnings)
grasprt_apply_isa_flags(grasprt_cli)
grasprt_apply_driver_flags(grasprt_cli)
install(TARGETS grasprt_cli RUNTIME DESTINATION bin)
