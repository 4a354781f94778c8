# End-to-end tests in git's t/ style, one script per behaviour (see test-lib.sh).
set(XMAP_SHELL_TESTS
)
foreach(t ${XMAP_SHELL_TESTS})
  add_test(NAME shell/${t} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${t}.sh)
  set_tests_properties(shell/${t} PROPERTIES
    ENVIRONMENT "XMAP=$<TARGET_FILE:xmap_exe>;XMAP_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endforeach()
