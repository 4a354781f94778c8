// What the commands that see share: the fleet's vocabulary and localiser, forays read from
// disk (frames, depth, odometry, labels, ground truth), and a progress bar.
#pragma once

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common.h"
#include "xmap/merge/matcher.h"
#include "xmap/vision/ebn.h"
#include "xmap/vision/frames.h"
#include "xmap/vision/localiser.h"

namespace xmap::cli {

// The default vocabulary's file: $XMAP_VOCABULARY, else share/xmap/default.xvoc beside the
// executable (the build tree), else ../share/xmap/default.xvoc (an installed tree).
Result<std::string> default_vocabulary_path(Context& ctx);
Result<std::string> read_file(const std::string& path, size_t limit);

// The largest vocabulary file read: the default one is about half a megabyte.
inline constexpr size_t kMaxVocabularyBytes = size_t{64} << 20;

// The repository's vocabulary; Code::invalid when its format names none.
Result<std::shared_ptr<const vision::Vocabulary>> repo_vocabulary(const Repository& repo);
Result<vision::FeatureParams> repo_features(const Repository& repo);
// The localiser over the live nodes of `state`.
Result<std::unique_ptr<vision::Localiser>> repo_localiser(const Repository& repo, const Oid& state);
// The live graph's neighbours of a node in `state` (edges followed through supersessions), the
// prior a foray verifies first. `repo` must outlive the function.
std::function<std::vector<Uuid>(const Uuid&)> live_neighbours(const Repository& repo, const Oid& state);
// Γ_M's matcher for this repository: the localiser's when the format names a vocabulary,
// else nullptr (the descriptor matcher).
Result<std::unique_ptr<Matcher>> repo_matcher(const Repository& repo);

// A foray on disk, as `xmap world foray` writes it or a user assembles it.
struct ForayInput {
  std::string frames;                  // DIR or VIDEO
  std::string depth, right, calib, odometry, gps, labels, truth;
};

struct RecordArgs {
  std::string nodes;
  ForayInput foray;
  uint64_t seed = 0;
  std::string message;
  std::string agent;
  bool json = false;
};

// The commands that see (vocab, world, localise, record --frames) need OpenCV's image and video
// I/O, whose hundred-odd shared libraries cost a quarter of a second at every start. Only the
// xmap-vision executable links them; xmap runs it in its own place for those commands, as git
// runs git-remote-https. xmap-vision sets record_frames_runner; in xmap it is null.
using RecordFramesFn = int (*)(Context&, Repository&, const PatchOptions&, const RecordArgs&);
extern RecordFramesFn record_frames_runner;
int run_record_frames(Context& ctx, Repository& repo, const PatchOptions& opts, const RecordArgs& a);
// Keeps the process's arguments for forward_to_vision (main calls it first).
void keep_arguments(int argc, char** argv);
// Replaces this process by xmap-vision (beside this executable) with the same arguments;
// returns an exit code only when that fails.
int forward_to_vision(Context& ctx);
// xmap's entries for the seeing commands: the names and summaries for --help, forwarding.
void setup_forward_vocab(CLI::App&, Context&);
void setup_forward_world(CLI::App&, Context&);
void setup_forward_fleet(CLI::App&, Context&);
void setup_forward_localise(CLI::App&, Context&);

struct ForayTables {
  vision::Intrinsics camera;
  bool camera_given = false;
  std::map<std::string, Pose> odometry, truth;
  std::map<std::string, std::string> labels;
  std::map<std::string, std::pair<double, double>> gps;
};

// Reads the side files; errors name the file and line.
Result<ForayTables> read_foray_tables(const ForayInput& in);

// Runs the frames of `in` through `foray` on both cores, in order. `on_frame` sees each
// outcome (for printing). A progress bar goes to stderr when it is a terminal.
Status drive_foray(Context& ctx, const ForayInput& in, const ForayTables& tables, const vision::Localiser& loc,
                   vision::Foray& foray, bool want_truth_quality,
                   const std::function<void(const vision::ForayFrame&, const vision::FrameOutcome&)>& on_frame);

// A progress bar on stderr, drawn only when stderr is a terminal.
class Progress {
 public:
  Progress(Context& ctx, std::string what, size_t total);
  ~Progress();
  void tick(size_t done);

 private:
  bool tty_;
  std::string what_;
  size_t total_;
  size_t last_ = size_t(-1);
};

// Pose errors of an estimate against ground truth: metres and degrees.
struct PoseError {
  double metres = 0, degrees = 0;
};
PoseError pose_error(const Pose& estimate, const Pose& truth);

}  // namespace xmap::cli
