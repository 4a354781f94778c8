# End-to-end tests in git's t/ style, one script per behaviour (see test-lib.sh).
set(XMAP_SHELL_TESTS
  t0000-basic
  t0001-help
  t1000-init
  t1100-record
  t1200-bad-input
  t1300-delete-revert
  t1400-log-show
  t1500-diff
  t1600-export-roundtrip
  t1700-fsck
  t1800-git-compat
  t2000-merge
  t2050-match
  t2100-transport
  t2200-hooks
  t2300-simulate
  t2400-git-merge-strategy
  t2500-vision
  t2600-market
  t2700-fleet
  t2800-central-load
  t3000-crash
  t3100-concurrent
  t3200-io-faults
  t3300-signed
  t3400-malicious
)
# Seconds the longest take under the sanitizers on 2 cores (build-asan's CTestCostData.txt,
# 2026-12-24). `ctest -j` starts tests in descending COST; a fresh clone has no cost data of its
# own, so without these the longest, numbered last, started last and ran alone at the end.
set(cost_t2700-fleet 452)
set(cost_t2800-central-load 300)
set(cost_t1200-bad-input 186)
set(cost_t3200-io-faults 144)
set(cost_t3000-crash 120)
foreach(t ${XMAP_SHELL_TESTS})
  add_test(NAME shell/${t} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${t}.sh)
  set_tests_properties(shell/${t} PROPERTIES
    ENVIRONMENT "XMAP=$<TARGET_FILE:xmap_exe>;XMAP_SOURCE_DIR=${PROJECT_SOURCE_DIR};XMAP_FAULTINJECT=$<TARGET_FILE:xmap_faultinject>")
  if(DEFINED cost_${t})
    set_tests_properties(shell/${t} PROPERTIES COST ${cost_${t}})
  endif()
endforeach()

# The case-study scripts of examples/, run on fleets of a few frames. It is named as an example,
# not a shell test, so that scripts/test.sh runs it in the normal tree and not under the
# sanitizers: its fleets run the code t2700 runs there, and under them it took 5 to 8 minutes of
# CI's 36 (2026-12-24), against 1.5 in the normal tree. Its COST starts it first there.
add_test(NAME example-case-studies COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/t2750-case-studies.sh)
set_tests_properties(example-case-studies PROPERTIES COST 90
  ENVIRONMENT "XMAP=$<TARGET_FILE:xmap_exe>;XMAP_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
