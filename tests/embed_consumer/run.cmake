# ctest driver: install the build tree into a fresh prefix, then configure,
# build and run the consumer project against it.
file(REMOVE_RECURSE ${WORK})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD} --prefix ${WORK}/prefix
  RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "install failed: ${rc}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SRC} -B ${WORK}/build -G Ninja
  -DCMAKE_PREFIX_PATH=${WORK}/prefix RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "consumer configure failed: ${rc}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK}/build RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "consumer build failed: ${rc}")
endif()
execute_process(COMMAND ${WORK}/build/consumer RESULT_VARIABLE rc OUTPUT_VARIABLE out)
message(STATUS "${out}")
if(rc OR NOT out MATCHES "embedded OK")
  message(FATAL_ERROR "consumer run failed: ${rc}")
endif()
# The weights C API on a file written by the CLI.
execute_process(COMMAND ${BUILD}/bin/grasprt make-sample -o ${WORK}/sample.grw
  RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "grasprt make-sample failed: ${rc}")
endif()
execute_process(COMMAND ${WORK}/build/consumer ${WORK}/sample.grw RESULT_VARIABLE rc
  OUTPUT_VARIABLE out ERROR_VARIABLE err)
message(STATUS "${out}${err}")
if(rc OR NOT out MATCHES "weights .*: 5 tensors, 'grasprt sample weights'")
  message(FATAL_ERROR "consumer run on sample.grw failed: ${rc}")
endif()
