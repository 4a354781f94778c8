add_executable(xmap_unit_tests
  codec_test.cpp
  jsonl_test.cpp
  repository_test.cpp
  merge_test.cpp
  live_test.cpp
  products_test.cpp)
target_include_directories(xmap_unit_tests PRIVATE ${CMAKE_SOURCE_DIR}/tests/support)
target_link_libraries(xmap_unit_tests PRIVATE xmap GTest::gtest_main xmap_warnings)
gtest_discover_tests(xmap_unit_tests)

# The data market: pure values, so a quick binary of its own.
add_executable(xmap_market_tests
  market_test.cpp
  ledger_test.cpp
  sampling_test.cpp
  catalogue_test.cpp)
target_link_libraries(xmap_market_tests PRIVATE xmap GTest::gtest_main xmap_warnings)
gtest_discover_tests(xmap_market_tests)

# The localiser, the vocabulary and the street world: OpenCV-heavy, so a binary of their own.
add_executable(xmap_vision_tests
  vocabulary_test.cpp
  world_test.cpp
  localiser_test.cpp)
target_include_directories(xmap_vision_tests PRIVATE ${CMAKE_SOURCE_DIR}/tests/support)
target_link_libraries(xmap_vision_tests PRIVATE xmap GTest::gtest_main xmap_warnings)
target_compile_definitions(xmap_vision_tests PRIVATE XMAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  XMAP_DEFAULT_VOCABULARY="${CMAKE_BINARY_DIR}/share/xmap/default.xvoc")
gtest_discover_tests(xmap_vision_tests)

# The network layer: real sockets, a git daemon, timeouts; about ten seconds.
add_executable(xmap_net_tests
  net_test.cpp)
target_link_libraries(xmap_net_tests PRIVATE xmap_net GTest::gtest_main xmap_warnings Threads::Threads)
gtest_discover_tests(xmap_net_tests)

# The fleet: FLEET.yaml, the plan, the board, cached logs (renders a few frames).
add_executable(xmap_fleet_tests
  fleet_test.cpp)
target_include_directories(xmap_fleet_tests PRIVATE ${CMAKE_SOURCE_DIR}/tests/support)
target_link_libraries(xmap_fleet_tests PRIVATE xmap GTest::gtest_main xmap_warnings)
target_compile_definitions(xmap_fleet_tests PRIVATE XMAP_DEFAULT_VOCABULARY="${CMAKE_BINARY_DIR}/share/xmap/default.xvoc")
gtest_discover_tests(xmap_fleet_tests)
