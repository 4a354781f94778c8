# One target per module; arrows point one way: base <- model <- storage <- merge <- vision,
# and model <- world (the street world renders frames; it knows nothing of repositories).
set(XMAP_INCLUDE ${CMAKE_CURRENT_SOURCE_DIR}/include)

add_library(xmap_base STATIC
  src/base/status.cpp
  src/base/hex.cpp
  src/base/sha1.cpp
  src/base/rng.cpp)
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
  src/storage/remote.cpp
  src/storage/document.cpp
  src/storage/writer_lock.cpp)
target_link_libraries(xmap_storage PUBLIC xmap_model
  PRIVATE xmap_warnings PkgConfig::LIBGIT2 ZLIB::ZLIB)
set_target_properties(xmap_storage PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 6)

add_library(xmap_merge STATIC
  src/merge/diff.cpp
  src/merge/fsck.cpp
  src/merge/revert.cpp
  src/merge/matcher.cpp
  src/merge/merge.cpp
  src/merge/verify.cpp
  src/merge/fetch.cpp
  src/merge/simulate.cpp
  src/merge/products.cpp)
target_link_libraries(xmap_merge PUBLIC xmap_storage PRIVATE xmap_warnings)

# The data market: prices, beliefs, samples, tenders and bandits, the catalogue. Values in,
# values out: no repositories, sockets or terminals.
add_library(xmap_market STATIC
  src/market/value.cpp
  src/market/beliefs.cpp
  src/market/sampling.cpp
  src/market/tender.cpp
  src/market/catalogue.cpp)
target_link_libraries(xmap_market PUBLIC xmap_merge PRIVATE xmap_warnings nlohmann_json::nlohmann_json)

# The localiser: features, the place vocabulary, verification; the matcher Γ_M uses.
add_library(xmap_vision STATIC
  src/vision/features.cpp
  src/vision/vocabulary.cpp
  src/vision/database.cpp
  src/vision/localiser.cpp
  src/vision/ebn.cpp
  src/vision/products.cpp)
target_include_directories(xmap_vision PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(xmap_vision PUBLIC xmap_market xmap_merge opencv_core opencv_imgproc opencv_features2d opencv_calib3d
  PRIVATE xmap_warnings)

# Frames from image files and videos: OpenCV's imgcodecs and videoio pull in a hundred-odd
# shared libraries (GDAL, ffmpeg, GStreamer), a quarter of a second at every start, so only
# the programs that read frames link this.
add_library(xmap_vision_io STATIC
  src/vision/frames.cpp)
target_link_libraries(xmap_vision_io PUBLIC xmap_vision opencv_imgcodecs opencv_videoio PRIVATE xmap_warnings)

# The street world: facades textured with real photographs, frames rendered by homography.
add_library(xmap_world STATIC
  src/world/world.cpp
  src/world/render.cpp
  src/world/foray.cpp)
target_include_directories(xmap_world PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(xmap_world PUBLIC xmap_model ${OpenCV_LIBS}
  PRIVATE xmap_warnings nlohmann_json::nlohmann_json)

# The market's network layer: HTTP/1.1 + JSON over cpp-httplib, and a delaying, counting TCP
# proxy. Only this module touches httplib or sockets.
add_library(xmap_net STATIC
  src/net/json.cpp
  src/net/http.cpp
  src/net/proxy.cpp)
# nlohmann_json is public: parse_json hands out nlohmann::json values.
target_link_libraries(xmap_net PUBLIC xmap_base nlohmann_json::nlohmann_json
  PRIVATE xmap_warnings PkgConfig::CPPHTTPLIB Threads::Threads)

# The fleet (Sections VII and VIII): FLEET.yaml, the plan of logs and drives, the
# synchronisation board, and the features of logs computed once. Processes and sockets are the
# CLI's (cli/cmd_fleet.cpp).
add_library(xmap_fleet STATIC
  src/fleet/config.cpp
  src/fleet/plan.cpp
  src/fleet/board.cpp
  src/fleet/cache.cpp)
target_link_libraries(xmap_fleet PUBLIC xmap_vision xmap_world
  PRIVATE xmap_warnings yaml-cpp nlohmann_json::nlohmann_json)

# The whole library, for the CLI and tests.
add_library(xmap INTERFACE)
target_link_libraries(xmap INTERFACE xmap_fleet xmap_net xmap_vision_io xmap_vision xmap_world xmap_market xmap_merge xmap_storage xmap_model xmap_base)
