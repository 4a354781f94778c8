// Shared helpers of the benchmark programs: command line, subprocesses timed by wall clock,
// a temporary directory, node generation and the small-node map builder.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <map>
#include <string_view>
#include <vector>

#include "xmap/model/node.h"

namespace bench {

using Clock = std::chrono::steady_clock;
// Seconds from `t0` to now.
double since(Clock::time_point t0);

// A failure of the benchmark itself (a subprocess failed, a check did not hold): exit 2.
struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Exit codes: 0 every target met, 1 a target missed, 2 the benchmark could not run.
inline constexpr int kExitPass = 0;
inline constexpr int kExitFail = 1;
inline constexpr int kExitError = 2;

// The command line: positional sizes, then
//   --xmap=PATH  the xmap binary (else $XMAP, else the one of this build)
//   --reps=N     repetitions of each timing (the median is reported)
//   --chunk=N    nodes per `xmap record` when building a map
//   --keep       keep the temporary directory and print its path
struct Args {
  std::vector<uint64_t> sizes;
  std::string xmap;
  int reps = 0;  // 0: the program's default
  uint64_t chunk = 0;
  bool keep = false;

  uint64_t size(size_t i, uint64_t fallback) const { return i < sizes.size() ? sizes[i] : fallback; }
  int reps_or(int fallback) const { return reps > 0 ? reps : fallback; }
};
// Parses argv; prints `usage` and exits 0 on --help, exits 2 on a bad argument.
Args parse_args(int argc, char** argv, std::string_view usage, size_t max_sizes);

// One subprocess. stdin comes from a file, stdout goes to a file or is captured; stderr is
// inherited so that failures are visible.
struct Spawn {
  std::vector<std::string> argv;  // argv[0] is looked up in PATH when it has no '/'
  std::string stdin_path = "/dev/null";
  std::string stdout_path = "/dev/null";
  bool capture = false;  // stdout into RunResult::out instead of stdout_path
};
struct RunResult {
  int exit_code = -1;  // 128 + signal when killed
  double seconds = 0;  // wall time from spawn to reaped, steady_clock
  std::string out;
};
RunResult run(const Spawn& spawn);
// run() that throws Error unless the process exits 0.
RunResult run_ok(const Spawn& spawn);
std::string join(const std::vector<std::string>& argv);

// A fresh directory under $TMPDIR (or /tmp), removed with everything in it on destruction
// unless kept.
class TempDir {
 public:
  explicit TempDir(bool keep);
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  std::string operator/(std::string_view name) const { return path_ + "/" + std::string(name); }

 private:
  std::string path_;
  bool keep_;
};

double median(std::vector<double> v);
// Bytes per second as MB/s (10^6 bytes).
double mb_per_s(double bytes, double seconds);

void write_file(const std::string& path, std::string_view data);
std::string read_file(const std::string& path);
// Trims trailing newlines (of a captured line of output).
std::string chomp(std::string s);

// A canonical node from `rng`: `count` descriptors of `size` random bytes ("orb"), and with
// `keypoints` one random keypoint (u in [0, 640), v in [0, 480)) per descriptor.
xmap::Node random_node(std::mt19937_64& rng, uint32_t size, uint32_t count, bool keypoints);
// The node's JSON line (what `xmap record --nodes` reads), with its newline.
void append_jsonl(const xmap::Node& node, std::string& out);

// The xmap binary to run: --xmap, else $XMAP, else the one this build made.
std::string xmap_binary(const Args& args);

// Builds maps of small nodes (64 bytes of descriptors, no keypoints) in a fresh repository
// with `xmap init` and `xmap record`, each record at most `chunk` nodes, printing progress
// to stderr.
class MapBuilder {
 public:
  MapBuilder(std::string xmap, std::string repo, std::string scratch, uint64_t seed);
  // `xmap init` of the repository.
  void init();
  // Records `count` new nodes in patches of at most `chunk` nodes; `label` names the map in
  // the progress lines.
  void add_nodes(uint64_t count, uint64_t chunk, std::string_view label);
  uint64_t nodes() const { return nodes_; }
  const std::string& repo() const { return repo_; }

  static constexpr uint32_t kDescriptorSize = 32;
  static constexpr uint32_t kDescriptorCount = 2;  // 64 bytes of descriptors a node

 private:
  std::string xmap_, repo_, scratch_;
  std::mt19937_64 rng_;
  uint64_t nodes_ = 0;
};

// The default chunk of MapBuilder::add_nodes.
inline constexpr uint64_t kDefaultChunk = 100000;

// `xmap -C repo ARGS...`.
std::vector<std::string> xmap_argv(const std::string& xmap, const std::string& repo,
                                   std::initializer_list<std::string> args);
// `git -C repo ARGS...`.
std::vector<std::string> git_argv(const std::string& repo, std::initializer_list<std::string> args);

// Sets the environment every subprocess sees: no system or global git configuration, a fixed
// identity, so that results do not depend on the user's setup.
void isolate_environment(const std::string& home);

// Times `spawn` `reps` times after one untimed warm-up run; returns the wall times.
std::vector<double> time_runs(const Spawn& spawn, int reps);

// Runs `run`, turning an exception into "error: ..." on stderr and kExitError: every
// benchmark's main.
int guarded_main(int argc, char** argv, int (*run)(int, char**));


// Sizes of git objects: how many, their sizes (as `git cat-file` gives them uncompressed) and
// their sizes as stored in `repo`, in all and by type.
struct ObjectSizes {
  uint64_t count = 0, size = 0, disk = 0;
  std::map<std::string, std::array<uint64_t, 3>> by_type;  // count, size, disk
};
// Describes every object listed (one id a line) in the file `list` with `git cat-file
// --batch-check` in `repo`; throws when git names a type that is not an object's, or describes
// another number of objects than `list` holds, or none.
ObjectSizes describe_objects(const std::string& repo, const std::string& list);

}  // namespace bench
