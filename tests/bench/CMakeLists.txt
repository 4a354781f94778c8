# Benchmark programs: built with the tests, run by hand (figures in README.md). Each times both
# sides of a comparison in one run and prints `ratio:` lines and a PASS/FAIL line; ctest only
# runs them at tiny sizes (bench-smoke) so that they keep building and running.
add_library(xmap_bench_util STATIC bench_util.cpp)
target_link_libraries(xmap_bench_util PUBLIC xmap PRIVATE xmap_warnings)
# The xmap binary the benchmarks run unless --xmap or $XMAP says otherwise.
target_compile_definitions(xmap_bench_util PRIVATE XMAP_BENCH_DEFAULT_XMAP="$<TARGET_FILE:xmap_exe>")

set(XMAP_BENCHMARKS bench_record bench_diff bench_state bench_merge bench_pull bench_match bench_market)
foreach(b ${XMAP_BENCHMARKS})
  add_executable(${b} ${b}.cpp)
  target_link_libraries(${b} PRIVATE xmap_bench_util xmap xmap_warnings)
  add_dependencies(${b} xmap_exe)
endforeach()
target_link_libraries(bench_record PRIVATE ZLIB::ZLIB)
target_link_libraries(bench_pull PRIVATE nlohmann_json::nlohmann_json)
target_link_libraries(bench_market PRIVATE nlohmann_json::nlohmann_json)
# bench_match builds its nodes with the tests' synthetic places.
target_include_directories(bench_match PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)

add_test(NAME bench-smoke
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/smoke.sh
    $<TARGET_FILE:bench_record> $<TARGET_FILE:bench_diff> $<TARGET_FILE:bench_state>
    $<TARGET_FILE:bench_merge> $<TARGET_FILE:bench_pull> $<TARGET_FILE:bench_match>
    $<TARGET_FILE:bench_market>)
set_tests_properties(bench-smoke PROPERTIES TIMEOUT 60 ENVIRONMENT "XMAP=$<TARGET_FILE:xmap_exe>")

# The localiser on the street world: EBN, false localisations, speed, scale, Γ_M (issue 4).
add_executable(bench_localise bench_localise.cpp)
target_link_libraries(bench_localise PRIVATE xmap_bench_util xmap xmap_cli xmap_warnings)
target_compile_definitions(bench_localise PRIVATE
  XMAP_DEFAULT_VOCABULARY="${CMAKE_BINARY_DIR}/share/xmap/default.xvoc")
add_dependencies(bench_localise default_vocabulary)
# At a tiny size, so that it keeps building and running (a missed target, exit 1, is accepted).
add_test(NAME bench-localise-smoke
  COMMAND bash -c "\"$0\" 2 100 300 1; rc=$?; test $rc -le 1" $<TARGET_FILE:bench_localise>)
set_tests_properties(bench-localise-smoke PROPERTIES TIMEOUT 600)
