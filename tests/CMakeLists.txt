find_package(GTest REQUIRED)
include(GoogleTest)

# The I/O fault shim (t3200): LD_PRELOADed into xmap, it fills the disk or fails fsync.
add_library(xmap_faultinject MODULE support/faultinject.c)
target_compile_options(xmap_faultinject PRIVATE -Wall -Wextra $<$<BOOL:${XMAP_WERROR}>:-Werror>)
target_link_libraries(xmap_faultinject PRIVATE ${CMAKE_DL_LIBS})
set_target_properties(xmap_faultinject PROPERTIES PREFIX "")

add_subdirectory(unit)
add_subdirectory(fuzz)
add_subdirectory(shell)
add_subdirectory(bench)

add_test(NAME man-lint COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/lint-man.sh ${PROJECT_SOURCE_DIR}/man)

# The README's main job runs in the suite, so that it cannot rot.
set(example_dir ${CMAKE_CURRENT_BINARY_DIR}/example-two-robots)
add_test(NAME example-two-robots
  COMMAND bash -c "rm -rf '${example_dir}' && exec bash '${PROJECT_SOURCE_DIR}/examples/two-robots.sh' '${example_dir}'")
# It exits non-zero if the robots do not converge, or any step fails.
set_tests_properties(example-two-robots PROPERTIES ENVIRONMENT "XMAP=$<TARGET_FILE:xmap_exe>")

# The scripted trade loop: three robots as separate xmap serve processes trade over 127.0.0.1.
set(trade_loop_dir ${CMAKE_CURRENT_BINARY_DIR}/example-trade-loop)
add_test(NAME example-trade-loop
  COMMAND bash -c "rm -rf '${trade_loop_dir}' && exec bash '${PROJECT_SOURCE_DIR}/examples/trade-loop.sh' '${trade_loop_dir}' 2")
set_tests_properties(example-trade-loop PROPERTIES ENVIRONMENT "XMAP=$<TARGET_FILE:xmap_exe>" TIMEOUT 600)
