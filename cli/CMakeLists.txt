set(XMAP_HOOKS ${PROJECT_SOURCE_DIR}/hooks/pre-receive)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/hooks_data.h
  COMMAND ${CMAKE_COMMAND} "-DHOOKS=${XMAP_HOOKS}" -DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/hooks_data.h
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_hooks.cmake
  DEPENDS ${XMAP_HOOKS} ${CMAKE_CURRENT_SOURCE_DIR}/embed_hooks.cmake)

add_library(xmap_cli STATIC
  ${CMAKE_CURRENT_BINARY_DIR}/hooks_data.h
  cmd_hooks.cpp
  common.cpp
  cmd_init.cpp
  cmd_record.cpp
  cmd_delete.cpp
  cmd_revert.cpp
  cmd_log.cpp
  cmd_show.cpp
  cmd_state.cpp
  cmd_stats.cpp
  cmd_diff.cpp
  cmd_export.cpp
  cmd_fsck.cpp
  cmd_merge.cpp
  cmd_remote.cpp
  cmd_fetch.cpp
  cmd_pull.cpp
  cmd_push.cpp
  cmd_clone.cpp
  cmd_simulate.cpp
  cmd_serve.cpp
  cmd_market.cpp
  cmd_trade.cpp
  cmd_proxy.cpp
  market.cpp
  vision.cpp
  forward.cpp
  plot.cpp
  process.cpp
  signing.cpp
  cmd_signers.cpp
  transfer.cpp)
target_include_directories(xmap_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_compile_definitions(xmap_cli PUBLIC XMAP_VERSION="${PROJECT_VERSION}")
target_link_libraries(xmap_cli PUBLIC xmap_net xmap_market xmap_vision xmap_merge xmap_storage xmap_model xmap_base CLI11::CLI11
  nlohmann_json::nlohmann_json PRIVATE xmap_warnings)
# Every command includes CLI11 and nlohmann/json, and instantiating their templates, not parsing
# them, is most of a command's compile time (a precompiled header saved 15%). Eight commands to
# a translation unit instantiate them once: the library builds in a third of the CPU time.
set_target_properties(xmap_cli PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)

# The commands that see: frames from files and videos, the street world (vision.h says why they
# live in an executable of their own).
add_library(xmap_cli_vision STATIC
  cmd_vocab.cpp
  cmd_world.cpp
  cmd_localise.cpp
  foray.cpp
  record_frames.cpp
  cmd_fleet.cpp)
target_link_libraries(xmap_cli_vision PUBLIC xmap_cli xmap_vision_io xmap_world xmap_fleet PRIVATE xmap_warnings)
set_target_properties(xmap_cli_vision PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)

add_executable(xmap_exe main.cpp)
set_target_properties(xmap_exe PROPERTIES OUTPUT_NAME xmap RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_link_libraries(xmap_exe PRIVATE xmap_cli xmap_warnings)
install(TARGETS xmap_exe RUNTIME DESTINATION bin)

add_executable(xmap_vision_exe main.cpp)
set_target_properties(xmap_vision_exe PROPERTIES OUTPUT_NAME xmap-vision RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_compile_definitions(xmap_vision_exe PRIVATE XMAP_VISION)
target_link_libraries(xmap_vision_exe PRIVATE xmap_cli_vision xmap_warnings)
install(TARGETS xmap_vision_exe RUNTIME DESTINATION bin)

# The merge strategy git runs for `git merge -s xmap` (git looks for git-merge-NAME in its
# exec-path and on PATH), beside xmap in the build tree and when installed.
add_executable(git_merge_xmap_exe git_merge_xmap.cpp)
set_target_properties(git_merge_xmap_exe PROPERTIES OUTPUT_NAME git-merge-xmap
  RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_link_libraries(git_merge_xmap_exe PRIVATE xmap_cli xmap_warnings)
install(TARGETS git_merge_xmap_exe RUNTIME DESTINATION bin)

# The default place vocabulary, trained at build time by the xmap just built from photographs
# no test evaluates on (scripts/train-vocabulary.sh, doc/vocabulary.md). Byte-identical run to run.
set(XMAP_DEFAULT_VOCABULARY ${CMAKE_BINARY_DIR}/share/xmap/default.xvoc)
add_custom_command(
  OUTPUT ${XMAP_DEFAULT_VOCABULARY}
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/train-vocabulary.sh $<TARGET_FILE:xmap_vision_exe> ${XMAP_DEFAULT_VOCABULARY}
  DEPENDS xmap_vision_exe ${PROJECT_SOURCE_DIR}/scripts/train-vocabulary.sh
  COMMENT "Training the default place vocabulary"
  VERBATIM)
add_custom_target(default_vocabulary ALL DEPENDS ${XMAP_DEFAULT_VOCABULARY})
install(FILES ${XMAP_DEFAULT_VOCABULARY} DESTINATION share/xmap)
