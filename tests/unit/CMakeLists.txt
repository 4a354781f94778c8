add_executable(xmap_unit_tests
  codec_test.cpp
  jsonl_test.cpp
  repository_test.cpp
  merge_test.cpp
  live_test.cpp)
target_include_directories(xmap_unit_tests PRIVATE ${CMAKE_SOURCE_DIR}/tests/support)
target_link_libraries(xmap_unit_tests PRIVATE xmap GTest::gtest_main xmap_warnings)
gtest_discover_tests(xmap_unit_tests)
