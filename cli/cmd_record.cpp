// xmap record: one patch from a JSON-lines file, or from a foray's camera frames by
// Experience-Based Navigation (a node only where the robot cannot localise).
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "common.h"
#include "vision.h"
#include "xmap/model/jsonl.h"

namespace xmap::cli {
namespace {


Result<std::string> read_input(const std::string& name) {
  int fd = name == "-" ? 0 : ::open(name.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Error(Code::invalid, "unable to open '{}': {}", name, std::strerror(errno));
  std::string data;
  struct stat st {};
  if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode)) data.reserve(size_t(st.st_size) + kJsonPadding);
  char buf[1 << 16];
  for (;;) {
    ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      int e = errno;
      if (fd) ::close(fd);
      return Error(Code::invalid, "unable to read '{}': {}", name, std::strerror(e));
    }
    if (n == 0) break;
    data.append(buf, size_t(n));
  }
  if (fd) ::close(fd);
  return make_padded(std::move(data));
}

int run_record(Context& ctx, const RecordArgs& a) {
  if (a.nodes.empty() == a.foray.frames.empty()) {
    *ctx.err << "error: give exactly one of --nodes FILE and --frames DIR|VIDEO\n";
    return kExitUsage;
  }
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(PatchOptions opts, patch_options(ctx, repo, a.agent, a.message));
  if (!a.foray.frames.empty()) {
    // Frames need OpenCV's image and video I/O, which only xmap-vision links.
    if (!record_frames_runner) return forward_to_vision(ctx);
    return record_frames_runner(ctx, repo, opts, a);
  }
  XMAP_ASSIGN_OR_REPORT(std::string text, read_input(a.nodes));
  std::string source = a.nodes == "-" ? "<stdin>" : a.nodes;
  XMAP_ASSIGN_OR_REPORT(PatchInput patch, parse_patch_jsonl(text, source, opts.agent));
  XMAP_ASSIGN_OR_REPORT(PatchResult r, record_patch(repo, patch, source, opts));
  print_patch_result(ctx, r, a.json);
  return kExitOk;
}

}  // namespace

void setup_record(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<RecordArgs>();
  CLI::App* cmd = app.add_subcommand("record", "Record a patch from JSON lines or from camera frames");
  cmd->add_option("--nodes", a->nodes, "JSON-lines file of nodes and deletions (- for stdin)");
  cmd->add_option("--frames", a->foray.frames, "A foray's frames: a directory of images (name order) or a video");
  cmd->add_option("--depth", a->foray.depth, "Depth images named as the frames (16-bit mm or 32-bit m)");
  cmd->add_option("--right", a->foray.right, "Right stereo images named as the frames (needs --calib baseline)");
  cmd->add_option("--calib", a->foray.calib, "Camera calibration (OpenCV YAML: camera_matrix, baseline)");
  cmd->add_option("--odometry", a->foray.odometry, "Odometry per frame: NAME tx ty tz qx qy qz qw");
  cmd->add_option("--gps", a->foray.gps, "GPS per frame: NAME x y (metres)");
  cmd->add_option("--labels", a->foray.labels, "Product per frame: NAME PRODUCT");
  cmd->add_option("--truth", a->foray.truth, "Ground-truth world pose per frame, kept with new nodes (test benches)");
  cmd->add_option("--seed", a->seed, "Seed of the new nodes' ids (default: the commit time)");
  cmd->add_option("-m,--message", a->message, "Subject of the patch");
  cmd->add_option("--agent", a->agent, "Recording agent");
  cmd->add_flag("--json", a->json, "Print the result as JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_record(ctx, *a); });
}

}  // namespace xmap::cli
