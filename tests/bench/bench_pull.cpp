// bench_pull: the bytes a pull receives against the bytes of the objects that were new to the
// puller, over a local path and over git:// (a `git daemon` on 127.0.0.1, what robots use).
//
// Target: bytes received by `xmap pull` (its `--json` "fetch"."bytes", as received on the wire)
// at most 1.05x the uncompressed size of the objects new to the puller, on both transports.
//
// Repository A gets BASE small nodes of history, B is `xmap clone`d from it and records NODES new
// nodes of ~4 KB of random descriptors in one patch; then fresh copies of A pull B, once by path
// and once over git://. The objects new to A are `git -C B rev-list --objects A_MAIN..main`;
// their sizes come from `git cat-file --batch-check`, uncompressed (%(objectsize)) and as packed
// in B (%(objectsize:disk)).
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <map>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "bench_util.h"

namespace {

constexpr std::string_view kUsage =
    "usage: bench_pull [NODES [BASE]] [--chunk=N] [--xmap=PATH] [--keep]\n"
    "  NODES      new nodes recorded on the peer, ~4 KB each (128 random 32-byte ORB descriptors;\n"
    "             default 1000)\n"
    "  BASE       small nodes of the history both share (default 1000)\n"
    "  --chunk=N  nodes per `xmap record` of the shared history (default 100)\n"
    "Each pull runs once (its bytes do not vary); --reps is accepted and ignored.\n"
    "Target: bytes received <= 1.05x the uncompressed bytes of the objects new to the puller,\n"
    "by path and over git://. Exit 0 PASS, 1 FAIL, 2 error.\n";

constexpr double kTarget = 1.05;
constexpr uint32_t kBigDescriptorCount = 128;  // x 32 bytes = 4096 bytes of descriptors a node

// The git daemon, killed on every way out: destructor (return, exception), SIGINT/SIGTERM/SIGHUP
// (handler), and the death of this process (PR_SET_PDEATHSIG in the child).
volatile sig_atomic_t g_daemon_pid = -1;

extern "C" void on_fatal_signal(int sig) {
  pid_t pid = g_daemon_pid;
  if (pid > 0) ::kill(pid, SIGTERM);
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

class GitDaemon {
 public:
  GitDaemon() = default;
  GitDaemon(const GitDaemon&) = delete;
  GitDaemon& operator=(const GitDaemon&) = delete;
  ~GitDaemon() { stop(); }

  // Serves every repository under `base_path` read-only on 127.0.0.1:`port`.
  void start(const std::string& base_path, int port) {
    std::vector<std::string> argv = {"git", "daemon", "--reuseaddr", "--export-all",
                                     "--base-path=" + base_path, "--listen=127.0.0.1",
                                     fmt::format("--port={}", port)};
    std::vector<char*> args;
    for (auto& a : argv) args.push_back(a.data());
    args.push_back(nullptr);
    for (int sig : {SIGINT, SIGTERM, SIGHUP}) ::signal(sig, on_fatal_signal);
    pid_t parent = ::getpid();
    pid_t pid = ::fork();
    if (pid < 0) throw bench::Error(fmt::format("fork: {}", std::strerror(errno)));
    if (pid == 0) {
      ::prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (::getppid() != parent) ::_exit(127);
      int null = ::open("/dev/null", O_RDWR);
      if (null >= 0) {
        ::dup2(null, 0);
        ::dup2(null, 1);
      }
      ::execvp(args[0], args.data());
      ::_exit(127);
    }
    pid_ = pid;
    g_daemon_pid = pid;
    fmt::print("  started {} (pid {})\n", bench::join(argv), pid);
  }

  // Still running?
  bool alive() {
    if (pid_ <= 0) return false;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      g_daemon_pid = -1;
      return false;
    }
    return true;
  }

  void stop() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    int status = 0;
    while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
    fmt::print("  stopped git daemon (pid {})\n", pid_);
    pid_ = -1;
    g_daemon_pid = -1;
  }

 private:
  pid_t pid_ = -1;
};

// A TCP port on 127.0.0.1 that nothing listened on a moment ago.
int free_port() {
  int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw bench::Error(fmt::format("socket: {}", std::strerror(errno)));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof addr;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    ::close(fd);
    throw bench::Error(fmt::format("bind 127.0.0.1:0: {}", std::strerror(errno)));
  }
  ::close(fd);
  return ntohs(addr.sin_port);
}

// Sizes of the objects reachable from `repo`'s main and not from `since`, as `repo` holds them.
bench::ObjectSizes new_objects(const std::string& repo, const std::string& since, const std::string& scratch) {
  std::string list = scratch + "/new-objects.txt";
  bench::run_ok({.argv = bench::git_argv(repo, {"rev-list", "--objects", "--no-object-names", "main", "^" + since}),
                 .stdout_path = list});
  bench::ObjectSizes s = bench::describe_objects(repo, list);
  std::filesystem::remove(list);
  return s;
}

struct Pull {
  std::string transport, url;
  uint64_t objects = 0, bytes = 0, commits = 0;
  double seconds = 0;
};

// `xmap -C repo remote add b URL`, then `xmap -C repo pull --json b`; checks that A ends where B
// is and returns what the fetch received.
Pull pull(const std::string& xmap, const std::string& repo, const std::string& transport, const std::string& url,
          const std::string& peer_main, const std::string& peer_state) {
  Pull p{transport, url};
  bench::run_ok({.argv = bench::xmap_argv(xmap, repo, {"remote", "add", "b", url})});
  std::vector<std::string> cmd = bench::xmap_argv(xmap, repo, {"pull", "--json", "b"});
  fmt::print("  + {}\n", bench::join(cmd));
  bench::RunResult r = bench::run_ok({.argv = cmd, .capture = true});
  p.seconds = r.seconds;
  fmt::print("    {}", r.out);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(r.out);
    p.bytes = j.at("fetch").at("bytes").get<uint64_t>();
    p.objects = j.at("fetch").at("objects").get<uint64_t>();
    p.commits = j.at("fetch").at("commits").get<uint64_t>();
    if (j.at("kind").get<std::string>() != "fast-forward")
      throw bench::Error(fmt::format("the pull over {} was not a fast-forward", transport));
    if (j.at("commit").get<std::string>() != peer_main || j.at("state").get<std::string>() != peer_state)
      throw bench::Error(fmt::format("after the pull over {} A is not where B is", transport));
  } catch (const nlohmann::json::exception& e) {
    throw bench::Error(fmt::format("cannot read the pull's JSON ({}): {}", e.what(), r.out));
  }
  std::string head =
      bench::chomp(bench::run_ok({.argv = bench::git_argv(repo, {"rev-parse", "main"}), .capture = true}).out);
  if (head != peer_main) throw bench::Error(fmt::format("after the pull over {} main is {}, not {}", transport, head, peer_main));
  return p;
}

int run(int argc, char** argv) {
  bench::Args args = bench::parse_args(argc, argv, kUsage, 2);
  const uint64_t nodes = args.size(0, 1000), base = args.size(1, 1000);
  const uint64_t chunk = args.chunk ? args.chunk : 100;
  const std::string xmap = bench::xmap_binary(args);
  bench::TempDir tmp(args.keep);
  bench::isolate_environment(tmp.path());
  GitDaemon daemon;  // declared after tmp: stopped before the directory goes

  fmt::print("bench_pull: A holds {} small nodes ({} commits); its clone B records {} nodes of {} B of descriptors\n",
             base, (base + chunk - 1) / chunk, nodes, bench::MapBuilder::kDescriptorSize * kBigDescriptorCount);
  fmt::print("  xmap: {}\n", xmap);
  const std::string a = tmp / "a.xmap", b = tmp / "b.xmap";
  bench::Clock::time_point t0 = bench::Clock::now();
  bench::MapBuilder side_a(xmap, a, tmp.path(), 1);
  side_a.init();
  side_a.add_nodes(base, chunk, "a");
  bench::run_ok({.argv = {xmap, "clone", "-q", a, b}});
  {
    std::mt19937_64 rng(2);
    std::string text;
    for (uint64_t i = 0; i < nodes; ++i)
      bench::append_jsonl(bench::random_node(rng, bench::MapBuilder::kDescriptorSize, kBigDescriptorCount, false), text);
    std::string file = tmp / "foray.jsonl";
    bench::write_file(file, text);
    bench::run_ok({.argv = bench::xmap_argv(xmap, b, {"record", "--nodes", file})});
    std::filesystem::remove(file);
  }
  fmt::print(stderr, "  built A ({} nodes) and B (+{} nodes) in {:.1f} s\n", base, nodes, bench::since(t0));

  auto rev = [&](const std::string& repo, const std::string& what) {
    return bench::chomp(bench::run_ok({.argv = bench::git_argv(repo, {"rev-parse", what}), .capture = true}).out);
  };
  const std::string a_main = rev(a, "main"), b_main = rev(b, "main"), b_state = rev(b, "main^{tree}");
  if (rev(b, "main^") != a_main) throw bench::Error("B's new commit is not on top of A's main");

  // What the pull should carry: the objects of B not reachable from A's main.
  bench::ObjectSizes want = new_objects(b, a_main, tmp.path());
  // For reference: the thin pack git itself would build for that range (as upload-pack does).
  std::string input = tmp / "revs.txt", pack = tmp / "thin.pack";
  bench::write_file(input, fmt::format("{}\n^{}\n", b_main, a_main));
  bench::run_ok({.argv = bench::git_argv(b, {"pack-objects", "--revs", "--thin", "--stdout", "-q"}),
                 .stdin_path = input,
                 .stdout_path = pack});
  const uint64_t git_pack = std::filesystem::file_size(pack);
  std::filesystem::remove(pack);
  std::filesystem::remove(input);

  fmt::print("\nobjects new to A (git -C B rev-list --objects {}..main | git cat-file --batch-check):\n",
             a_main.substr(0, 12));
  fmt::print("  {:<8} {:>8} {:>16} {:>16}\n", "type", "objects", "uncompressed B", "packed in B");
  for (const auto& [type, t] : want.by_type) fmt::print("  {:<8} {:>8} {:>16} {:>16}\n", type, t[0], t[1], t[2]);
  fmt::print("  {:<8} {:>8} {:>16} {:>16}\n", "total", want.count, want.size, want.disk);
  fmt::print("  reference: git -C B pack-objects --revs --thin --stdout of the range: {} B ({:.4f}x uncompressed)\n",
             git_pack, double(git_pack) / double(want.size));

  // Each pull into its own copy of A as it is now.
  fmt::print("\npulls (each into a fresh copy of A, fast-forward expected):\n");
  std::vector<Pull> pulls;
  {
    std::string repo = tmp / "a-path.xmap";
    bench::run_ok({.argv = {"cp", "-a", a, repo}});
    pulls.push_back(pull(xmap, repo, "path", b, b_main, b_state));
  }
  {
    std::string repo = tmp / "a-daemon.xmap";
    bench::run_ok({.argv = {"cp", "-a", a, repo}});
    int port = free_port();
    std::string url = fmt::format("git://127.0.0.1:{}/b.xmap", port);
    daemon.start(tmp.path(), port);
    bool ready = false;
    for (int i = 0; i < 100 && !ready; ++i) {
      if (!daemon.alive()) throw bench::Error("git daemon exited");
      ready = bench::run({.argv = {"sh", "-c", "exec git ls-remote \"$0\" >/dev/null 2>&1", url}}).exit_code == 0;
      if (!ready) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    if (!ready) throw bench::Error(fmt::format("git daemon does not serve {}", url));
    pulls.push_back(pull(xmap, repo, "git://", url, b_main, b_state));
    daemon.stop();
  }
  for (const Pull& p : pulls) {
    if (p.commits != 1) throw bench::Error(fmt::format("the pull over {} verified {} commits, not 1", p.transport, p.commits));
    if (p.objects != want.count)
      fmt::print("  note: the pull over {} received {} objects, {} were new\n", p.transport, p.objects, want.count);
  }

  fmt::print("\n  {:<8} {:>8} {:>16} {:>16} {:>13} {:>10}\n", "via", "objects", "bytes received", "/ uncompressed",
             "/ packed in B", "pull (s)");
  for (const Pull& p : pulls)
    fmt::print("  {:<8} {:>8} {:>16} {:>15.4f}x {:>12.4f}x {:>10.3f}\n", p.transport, p.objects, p.bytes,
               double(p.bytes) / double(want.size), double(p.bytes) / double(want.disk), p.seconds);

  fmt::print("\n");
  bool pass = true;
  for (const Pull& p : pulls) {
    fmt::print("ratio: bytes received over {} / uncompressed new objects = {:.4f}x (target <= {:.2f}x)\n", p.transport,
               double(p.bytes) / double(want.size), kTarget);
    fmt::print("ratio: bytes received over {} / new objects as packed in B = {:.4f}x (reference)\n", p.transport,
               double(p.bytes) / double(want.disk));
  }
  for (const Pull& p : pulls) {
    bool ok = double(p.bytes) <= kTarget * double(want.size);
    pass = pass && ok;
    fmt::print("{}: a pull over {} received {} B for {} B of new objects ({:.4f}x, target <= {:.2f}x)\n",
               ok ? "PASS" : "FAIL", p.transport, p.bytes, want.size, double(p.bytes) / double(want.size), kTarget);
  }
  fmt::print("{}: bench_pull\n", pass ? "PASS" : "FAIL");
  return pass ? bench::kExitPass : bench::kExitFail;
}

}  // namespace

int main(int argc, char** argv) { return bench::guarded_main(argc, argv, run); }
