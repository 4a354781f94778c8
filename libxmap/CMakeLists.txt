# One target per module; arrows point one way: base <- model <- storage <- merge.
set(XMAP_INCLUDE ${CMAKE_CURRENT_SOURCE_DIR}/include)

add_library(xmap_base STATIC
  src/base/status.cpp
  src/base/hex.cpp
  src/base/sha1.cpp)
target_include_directories(xmap_base PUBLIC ${XMAP_INCLUDE})
target_link_libraries(xmap_base PUBLIC fmt::fmt PRIVATE xmap_warnings OpenSSL::Crypto)

add_library(xmap_model STATIC
  src/model/uuid.cpp
  src/model/node.cpp
  src/model/codec.cpp
  src/model/base64.cpp
  src/model/jsonl.cpp)
target_link_libraries(xmap_model PUBLIC xmap_base Eigen3::Eigen
  PRIVATE xmap_warnings simdjson::simdjson)

add_library(xmap_storage STATIC
  src/storage/git.cpp
  src/storage/layout.cpp
  src/storage/pack_writer.cpp
  src/storage/tree_writer.cpp
  src/storage/repository.cpp
  src/storage/patch.cpp
  src/storage/overlay.cpp
  src/storage/derive.cpp
  src/storage/live.cpp
  src/storage/remote.cpp)
target_link_libraries(xmap_storage PUBLIC xmap_model
  PRIVATE xmap_warnings PkgConfig::LIBGIT2 ZLIB::ZLIB)

add_library(xmap_merge STATIC
  src/merge/diff.cpp
  src/merge/fsck.cpp
  src/merge/revert.cpp
  src/merge/matcher.cpp
  src/merge/merge.cpp
  src/merge/verify.cpp
  src/merge/fetch.cpp
  src/merge/simulate.cpp)
target_link_libraries(xmap_merge PUBLIC xmap_storage PRIVATE xmap_warnings)

# The whole library, for the CLI and tests.
add_library(xmap INTERFACE)
target_link_libraries(xmap INTERFACE xmap_merge xmap_storage xmap_model xmap_base)
