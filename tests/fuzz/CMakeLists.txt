# libFuzzer targets for what peers and files control (README "Reliability"): the node decoder,
# the JSON-lines reader, the tree validator of fetch and the market's messages. Each is built
# twice: fuzz_NAME, libFuzzer's main, when XMAP_FUZZ is on (clang; scripts/fuzz.sh), and
# fuzz_replay_NAME, which the suite runs over the seed corpus in corpus/NAME.
set(fuzz_targets node jsonl tree market)
set(fuzz_libs_node xmap_model)
set(fuzz_libs_jsonl xmap_model)
set(fuzz_libs_tree xmap_merge PkgConfig::LIBGIT2)
set(fuzz_libs_market xmap_market xmap_net)

foreach(t ${fuzz_targets})
  add_executable(fuzz_replay_${t} fuzz_${t}.cpp replay_main.cpp)
  target_link_libraries(fuzz_replay_${t} PRIVATE ${fuzz_libs_${t}} xmap_warnings)
  add_test(NAME fuzz-replay/${t} COMMAND fuzz_replay_${t} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t})
  if(XMAP_FUZZ)
    add_executable(fuzz_${t} fuzz_${t}.cpp)
    target_link_libraries(fuzz_${t} PRIVATE ${fuzz_libs_${t}} xmap_warnings)
    target_compile_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()
