// Features of a fleet's logs, computed once per frame and reused by every robot, arm and trial
// that drives the log: each frame is rendered (with exact depth) and extracted once, and kept as
// the node EBN would record there, with the frame's odometry and ground truth. Driving a cached
// log gives exactly what driving its rendered frames gives (a unit test compares the two).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "xmap/fleet/config.h"
#include "xmap/fleet/plan.h"
#include "xmap/model/node.h"
#include "xmap/status.h"
#include "xmap/vision/ebn.h"
#include "xmap/vision/localiser.h"
#include "xmap/world/world.h"

namespace xmap::fleet {

struct CachedFrame {
  std::string name;
  Pose odometry;           // this frame's pose in the previous one's (identity first)
  Pose world_from_camera;  // ground truth
  std::string product;
  double along = 0;
  Node features;           // keypoints, descriptors, landmarks, camera; no id, edges or agent
};

struct CachedLog {
  LogSpec spec;
  std::vector<CachedFrame> frames;
};

// The localiser's intrinsics of a world camera (calibrated: the renderer's are exact).
vision::Intrinsics intrinsics_of(const world::Camera& camera);

// The foray options a log is driven with.
world::ForayOptions foray_options(const Config& config, const LogSpec& log);

// Renders and extracts every frame of `log` with the localiser's features (threads: that
// many frames at once; 0 for all cores).
Result<CachedLog> make_log(const world::World& world, const vision::Localiser& loc, const Config& config,
                           const LogSpec& log, unsigned threads);
// One file per log: written to a temporary sibling and renamed.
Status write_log(const CachedLog& log, const std::filesystem::path& file);
Result<CachedLog> read_log(const std::filesystem::path& file);

// The frame for EBN: the cached features quantised with `loc`'s vocabulary.
vision::ForayFrame foray_frame(const CachedFrame& f, const vision::Localiser& loc, size_t index);

// The cache directory's key: a hash of everything a log's features depend on (world seed or
// directory, spacing, frames, the feature parameters and vocabulary), so that a cache made
// for another setting is never read.
std::string cache_key(const Config& config, const std::string& features, const std::string& vocabulary);

// The file of a log in the cache: its id, condition and seed, so that one cache directory can
// serve fleets whose plans give one id another drive ("ST-ANNES-03-dusk-1f2e.xflog").
std::string log_file_name(const LogSpec& log);

}  // namespace xmap::fleet
