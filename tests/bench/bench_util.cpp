#include "bench_util.h"

#include <sstream>

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include <fmt/format.h>

#include "xmap/model/codec.h"
#include "xmap/model/jsonl.h"

extern char** environ;

namespace bench {

double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

namespace {

[[noreturn]] void usage_error(std::string_view usage, const std::string& what) {
  fmt::print(stderr, "error: {}\n{}", what, usage);
  std::exit(kExitError);
}

uint64_t parse_number(std::string_view text, std::string_view usage) {
  uint64_t v = 0;
  auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || p != text.data() + text.size() || text.empty())
    usage_error(usage, fmt::format("'{}' is not a number", text));
  return v;
}

}  // namespace

Args parse_args(int argc, char** argv, std::string_view usage, size_t max_sizes) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    std::string_view s = argv[i];
    auto value = [&](std::string_view flag) -> std::string_view {
      if (s.size() > flag.size() && s.substr(0, flag.size()) == flag && s[flag.size()] == '=')
        return s.substr(flag.size() + 1);
      if (s == flag) {
        if (i + 1 >= argc) usage_error(usage, fmt::format("{} needs a value", flag));
        return argv[++i];
      }
      return {};
    };
    if (s == "-h" || s == "--help") {
      fmt::print("{}", usage);
      std::exit(0);
    } else if (s == "--keep") {
      a.keep = true;
    } else if (s.starts_with("--xmap")) {
      a.xmap = std::string(value("--xmap"));
      if (a.xmap.empty()) usage_error(usage, fmt::format("unknown option '{}'", s));
    } else if (s.starts_with("--reps")) {
      std::string_view v = value("--reps");
      a.reps = static_cast<int>(parse_number(v, usage));
      if (a.reps < 1) usage_error(usage, "--reps must be at least 1");
    } else if (s.starts_with("--chunk")) {
      a.chunk = parse_number(value("--chunk"), usage);
      if (a.chunk < 1) usage_error(usage, "--chunk must be at least 1");
    } else if (s.starts_with("-")) {
      usage_error(usage, fmt::format("unknown option '{}'", s));
    } else {
      if (a.sizes.size() == max_sizes) usage_error(usage, "too many sizes");
      a.sizes.push_back(parse_number(s, usage));
      if (a.sizes.back() == 0) usage_error(usage, "sizes must be positive");
    }
  }
  return a;
}

std::string join(const std::vector<std::string>& argv) {
  std::string out;
  for (const auto& a : argv) {
    if (!out.empty()) out += ' ';
    out += a;
  }
  return out;
}

RunResult run(const Spawn& spawn) {
  std::vector<char*> args;
  for (const auto& a : spawn.argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);

  int pipe_fds[2] = {-1, -1};
  if (spawn.capture && ::pipe2(pipe_fds, O_CLOEXEC) != 0)
    throw Error(fmt::format("pipe: {}", std::strerror(errno)));
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, spawn.stdin_path.c_str(), O_RDONLY, 0);
  if (spawn.capture)
    posix_spawn_file_actions_adddup2(&actions, pipe_fds[1], 1);
  else
    posix_spawn_file_actions_addopen(&actions, 1, spawn.stdout_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);

  RunResult r;
  Clock::time_point t0 = Clock::now();
  pid_t pid = -1;
  int rc = ::posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawn.capture) ::close(pipe_fds[1]);
  if (rc != 0) {
    if (spawn.capture) ::close(pipe_fds[0]);
    throw Error(fmt::format("cannot run '{}': {}", spawn.argv[0], std::strerror(rc)));
  }
  if (spawn.capture) {
    char buf[1 << 16];
    for (;;) {
      ssize_t n = ::read(pipe_fds[0], buf, sizeof buf);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      r.out.append(buf, static_cast<size_t>(n));
    }
    ::close(pipe_fds[0]);
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw Error(fmt::format("waitpid: {}", std::strerror(errno)));
  }
  r.seconds = since(t0);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return r;
}

RunResult run_ok(const Spawn& spawn) {
  RunResult r = run(spawn);
  if (r.exit_code != 0) throw Error(fmt::format("'{}' exited with {}", join(spawn.argv), r.exit_code));
  return r;
}

TempDir::TempDir(bool keep) : keep_(keep) {
  const char* base = std::getenv("TMPDIR");
  std::string tmpl = std::string(base && *base ? base : "/tmp") + "/xmap-bench-XXXXXX";
  if (!::mkdtemp(tmpl.data())) throw Error(fmt::format("mkdtemp '{}': {}", tmpl, std::strerror(errno)));
  path_ = tmpl;
}

TempDir::~TempDir() {
  if (keep_) {
    fmt::print(stderr, "kept {}\n", path_);
    return;
  }
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
  if (ec) fmt::print(stderr, "warning: cannot remove {}: {}\n", path_, ec.message());
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  size_t n = v.size();
  return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

double mb_per_s(double bytes, double seconds) { return seconds > 0 ? bytes / 1e6 / seconds : 0; }

void write_file(const std::string& path, std::string_view data) {
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) throw Error(fmt::format("cannot create '{}': {}", path, std::strerror(errno)));
  bool ok = std::fwrite(data.data(), 1, data.size(), f) == data.size();
  ok = std::fclose(f) == 0 && ok;
  if (!ok) throw Error(fmt::format("cannot write '{}'", path));
}

std::string read_file(const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw Error(fmt::format("cannot open '{}': {}", path, std::strerror(errno)));
  std::string out;
  char buf[1 << 16];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
  std::fclose(f);
  return out;
}

std::string chomp(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.pop_back();
  return s;
}

xmap::Node random_node(std::mt19937_64& rng, uint32_t size, uint32_t count, bool keypoints) {
  xmap::Node n;
  n.id = xmap::Uuid::random(rng);
  n.agent = "bench";
  n.descriptors.kind = "orb";
  n.descriptors.size = size;
  n.descriptors.data.resize(size_t(size) * count);
  for (size_t i = 0; i < n.descriptors.data.size(); i += 8) {
    uint64_t v = rng();
    size_t k = std::min<size_t>(8, n.descriptors.data.size() - i);
    std::memcpy(n.descriptors.data.data() + i, &v, k);
  }
  if (keypoints) {
    n.keypoints.reserve(count);
    for (uint32_t i = 0; i < count; ++i) {
      // 24 random bits scaled to the image: exact in f32, printed in at most 9 digits.
      float u = static_cast<float>(rng() >> 40) * (640.0f / 16777216.0f);
      float v = static_cast<float>(rng() >> 40) * (480.0f / 16777216.0f);
      n.keypoints.emplace_back(u, v);
    }
  }
  xmap::Status s = xmap::canonicalize(n);
  if (!s.ok()) throw Error("generated node is not canonical: " + s.message());
  return n;
}

void append_jsonl(const xmap::Node& node, std::string& out) {
  xmap::node_to_json(node, out);
  out += '\n';
}

std::string xmap_binary(const Args& args) {
  if (!args.xmap.empty()) return args.xmap;
  if (const char* env = std::getenv("XMAP"); env && *env) return env;
  return XMAP_BENCH_DEFAULT_XMAP;  // $<TARGET_FILE:xmap_exe> of this build
}

std::vector<std::string> xmap_argv(const std::string& xmap, const std::string& repo,
                                   std::initializer_list<std::string> args) {
  std::vector<std::string> v{xmap, "-C", repo};
  v.insert(v.end(), args);
  return v;
}

std::vector<std::string> git_argv(const std::string& repo, std::initializer_list<std::string> args) {
  std::vector<std::string> v{"git", "-C", repo};
  v.insert(v.end(), args);
  return v;
}

void isolate_environment(const std::string& home) {
  ::setenv("HOME", home.c_str(), 1);
  ::setenv("XDG_CONFIG_HOME", home.c_str(), 1);
  ::setenv("GIT_CONFIG_NOSYSTEM", "1", 1);
  ::setenv("GIT_CONFIG_GLOBAL", "/dev/null", 1);
  ::setenv("GIT_AUTHOR_NAME", "bench", 1);
  ::setenv("GIT_AUTHOR_EMAIL", "bench@xmap", 1);
  ::setenv("GIT_COMMITTER_NAME", "bench", 1);
  ::setenv("GIT_COMMITTER_EMAIL", "bench@xmap", 1);
  ::unsetenv("GIT_DIR");
  ::unsetenv("GIT_WORK_TREE");
  ::unsetenv("GIT_INDEX_FILE");
  ::unsetenv("GIT_OBJECT_DIRECTORY");
}

std::vector<double> time_runs(const Spawn& spawn, int reps) {
  run_ok(spawn);  // warm-up: page cache, dynamic loader
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) t.push_back(run_ok(spawn).seconds);
  return t;
}

MapBuilder::MapBuilder(std::string xmap, std::string repo, std::string scratch, uint64_t seed)
    : xmap_(std::move(xmap)), repo_(std::move(repo)), scratch_(std::move(scratch)), rng_(seed) {}

void MapBuilder::init() {
  run_ok({.argv = {xmap_, "init", "--vocabulary", "none", "--agent", "bench", repo_}});
}

void MapBuilder::add_nodes(uint64_t count, uint64_t chunk, std::string_view label) {
  std::fflush(stdout);  // progress goes to stderr: keep it after what was printed before
  Clock::time_point t0 = Clock::now();
  std::string file = scratch_ + "/chunk.jsonl";
  std::string text;
  uint64_t done = 0;
  while (done < count) {
    uint64_t n = std::min(chunk, count - done);
    text.clear();
    for (uint64_t i = 0; i < n; ++i) append_jsonl(random_node(rng_, kDescriptorSize, kDescriptorCount, false), text);
    write_file(file, text);
    run_ok({.argv = xmap_argv(xmap_, repo_, {"record", "--nodes", file})});
    done += n;
    nodes_ += n;
    if (count > chunk)
      fmt::print(stderr, "  [{}] recorded {}/{} nodes ({:.1f} s)\n", label, done, count, since(t0));
  }
  std::filesystem::remove(file);
}

int guarded_main(int argc, char** argv, int (*run)(int, char**)) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return kExitError;
  }
}


ObjectSizes describe_objects(const std::string& repo, const std::string& list) {
  std::string out = run_ok({.argv = git_argv(repo, {"cat-file", "--batch-check=%(objecttype) %(objectsize) "
                                                                "%(objectsize:disk)"}),
                            .stdin_path = list,
                            .capture = true})
                        .out;
  ObjectSizes s;
  std::istringstream in(out);
  std::string type;
  uint64_t size = 0, disk = 0;
  while (in >> type >> size >> disk) {
    if (type != "commit" && type != "tree" && type != "blob" && type != "tag")
      throw Error(fmt::format("git cat-file --batch-check said '{}'", type));
    ++s.count;
    s.size += size;
    s.disk += disk;
    auto& t = s.by_type[type];
    ++t[0];
    t[1] += size;
    t[2] += disk;
  }
  std::string listed = read_file(list);
  uint64_t lines = uint64_t(std::count(listed.begin(), listed.end(), '\n'));
  if (s.count != lines || s.count == 0)
    throw Error(fmt::format("git cat-file described {} of the {} objects listed", s.count, lines));
  return s;
}

}  // namespace bench
