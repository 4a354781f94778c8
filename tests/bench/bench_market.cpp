// bench_market: the market over 127.0.0.1 (issue 5), both targets in one run.
//
// Tender: SELLERS robots, each with its own map recorded from a foray of one street of the
// street world (another seed and condition each, so the maps differ), each `xmap serve`d, and a
// buyer with a foray of its own runs `xmap trade --strategy all --json` against all of them,
// --reps times. A round's tendering (its "states"."tendering"."seconds": hello and tender to
// every seller in parallel) against the sellers' own time to decode the sample and localise it
// (the largest "offers"[]."seconds"): the overhead is the difference.
// Target: median overhead <= 50 ms.
//
// Purchase: a seller holds a product of NODES synthetic nodes (1000 random 32-byte ORB
// descriptors and keypoints each, ~40 KB a blob, as real nodes) and a smaller second product; a
// fresh buyer, holding none of them, runs `xmap market buy PEER PRODUCT --json`. The bytes it
// received ("bytes", as on the wire) against the uncompressed sizes of the objects the purchase
// brought: every object reachable from the product's commit that the buyer did not hold before.
// Target: at most 1.05x.
#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "bench_util.h"

namespace {

constexpr std::string_view kUsage =
    "usage: bench_market [SELLERS [NODES [FRAMES]]] [--reps=R] [--budget=BYTES] [--xmap=PATH] [--keep]\n"
    "  SELLERS   seller robots of the tender rounds, each serving its own map of one street\n"
    "            (default 5)\n"
    "  NODES     nodes of the product bought (1000 random 32-byte ORB descriptors and keypoints\n"
    "            each, ~40 KB a node blob; default 1000)\n"
    "  FRAMES    at most this many frames a foray of the street (default: the whole street, 39)\n"
    "  --reps=R  tender rounds (default 10); the overhead's median and maximum are reported\n"
    "  --budget=BYTES  the buyer's sample budget (xmap trade --budget; default xmap's, 65536)\n"
    "--chunk is accepted and ignored.\n"
    "Targets: a tender round's overhead over the sellers' localisation time <= 50 ms (median);\n"
    "bytes a purchase received <= 1.05x the uncompressed objects it brought. Exit 0 PASS, 1 FAIL,\n"
    "2 error.\n";

constexpr double kOverheadTarget = 0.050;  // seconds
constexpr double kBytesTarget = 1.05;
constexpr uint32_t kDescriptorSize = 32;
constexpr uint32_t kDescriptorCount = 1000;
// Commit dates of every record, trade and purchase, so that the maps are the same bytes each run.
constexpr const char* kDate = "@1767225600 +0000";
// The street every robot drives: 4 products over 40 m (the world's catalogue line).
constexpr const char* kStreet = "ALPHA";
constexpr const char* kCatalogue = "ALPHA 4 40\n";
// Sellers' conditions in turn; the buyer drives in daylight.
constexpr std::array<const char*, 8> kConditions = {"day", "overcast", "dusk", "sun", "dawn", "rain", "noise", "fog"};
constexpr std::string_view kProduct = "BENCH/00", kOtherProduct = "BENCH/01";

// Every `xmap serve` this program started, for the signal handler: a serve stops its git daemon
// on SIGTERM (and that daemon dies with it anyway, through its own PR_SET_PDEATHSIG).
constexpr size_t kMaxServes = 64;
volatile sig_atomic_t g_serve_pids[kMaxServes];

extern "C" void on_fatal_signal(int sig) {
  for (size_t i = 0; i < kMaxServes; ++i) {
    pid_t pid = g_serve_pids[i];
    if (pid > 0) ::kill(pid, SIGTERM);
  }
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

struct Endpoint {
  std::string agent, market, git;
};

// The serves of one part of the benchmark, each stopped with SIGTERM and reaped on every way
// out: stop() (checked), the destructor (return, exception), a signal (the handler), and this
// process's death (PR_SET_PDEATHSIG in the child).
class Serves {
 public:
  Serves() = default;
  Serves(const Serves&) = delete;
  Serves& operator=(const Serves&) = delete;
  ~Serves() {
    try {
      stop();
    } catch (const std::exception& e) {
      fmt::print(stderr, "warning: {}\n", e.what());
    }
  }

  // `xmap -C repo serve` on 127.0.0.1, any free ports; returns once its ready file says where.
  Endpoint start(const std::string& xmap, const std::string& repo, const std::string& scratch,
                 const std::string& name) {
    const std::string ready = scratch + "/" + name + ".ready", log = scratch + "/" + name + ".log";
    std::vector<std::string> argv = bench::xmap_argv(xmap, repo, {"serve", "--listen", "127.0.0.1:0", "--ready-file",
                                                                  ready, "--log", log});
    std::vector<char*> args;
    for (auto& a : argv) args.push_back(a.data());
    args.push_back(nullptr);
    for (int sig : {SIGINT, SIGTERM, SIGHUP}) ::signal(sig, on_fatal_signal);
    size_t slot = 0;
    while (slot < kMaxServes && g_serve_pids[slot] > 0) ++slot;
    if (slot == kMaxServes) throw bench::Error("too many serves at once");
    std::fflush(stdout);
    const pid_t parent = ::getpid();
    pid_t pid = ::fork();
    if (pid < 0) throw bench::Error(fmt::format("fork: {}", std::strerror(errno)));
    if (pid == 0) {
      ::prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (::getppid() != parent) ::_exit(127);
      int in = ::open("/dev/null", O_RDONLY);
      int out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (in >= 0) ::dup2(in, 0);
      if (out >= 0) {
        ::dup2(out, 1);
        ::dup2(out, 2);
      }
      ::execv(args[0], args.data());
      ::_exit(127);
    }
    g_serve_pids[slot] = pid;
    running_.push_back({pid, name, log});

    const bench::Clock::time_point t0 = bench::Clock::now();
    while (!std::filesystem::exists(ready)) {
      int status = 0;
      if (::waitpid(pid, &status, WNOHANG) == pid) {
        forget(pid);
        throw bench::Error(fmt::format("'{}' exited at start ({}):\n{}", bench::join(argv), describe(status),
                                       bench::read_file(log)));
      }
      if (bench::since(t0) > 30) throw bench::Error(fmt::format("'{}' not ready within 30 s", bench::join(argv)));
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    Endpoint e;
    try {
      nlohmann::json j = nlohmann::json::parse(bench::read_file(ready));
      e.agent = j.at("agent").get<std::string>();
      e.market = j.at("market").get<std::string>();
      e.git = j.at("git").get<std::string>();
    } catch (const nlohmann::json::exception& ex) {
      throw bench::Error(fmt::format("cannot read {}'s ready file: {}", name, ex.what()));
    }
    fmt::print("  serving {} (pid {}): {} {}\n", e.agent, pid, e.market, e.git);
    return e;
  }

  // SIGTERM to every serve, then reaps them (SIGKILL after 10 s); throws when one did not exit 0.
  void stop() {
    for (const Running& r : running_) ::kill(r.pid, SIGTERM);
    std::string failed;
    for (const Running& r : running_) {
      int status = 0;
      const bench::Clock::time_point t0 = bench::Clock::now();
      bool killed = false;
      for (;;) {
        pid_t got = ::waitpid(r.pid, &status, WNOHANG);
        if (got == r.pid || (got < 0 && errno != EINTR)) break;
        if (!killed && bench::since(t0) > 10) {
          ::kill(r.pid, SIGKILL);
          killed = true;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
      forget_slot(r.pid);
      if (killed || !WIFEXITED(status) || WEXITSTATUS(status) != 0)
        failed += fmt::format(" {} ({}{})", r.name, killed ? "killed after 10 s, " : "", describe(status));
    }
    if (!running_.empty()) fmt::print("  stopped {} serve(s)\n", running_.size());
    running_.clear();
    if (!failed.empty()) throw bench::Error("xmap serve did not stop cleanly:" + failed);
  }

 private:
  struct Running {
    pid_t pid;
    std::string name, log;
  };

  static std::string describe(int status) {
    if (WIFEXITED(status)) return fmt::format("exit {}", WEXITSTATUS(status));
    if (WIFSIGNALED(status)) return fmt::format("signal {}", WTERMSIG(status));
    return "?";
  }
  static void forget_slot(pid_t pid) {
    for (size_t i = 0; i < kMaxServes; ++i)
      if (g_serve_pids[i] == pid) g_serve_pids[i] = -1;
  }
  void forget(pid_t pid) {
    forget_slot(pid);
    std::erase_if(running_, [pid](const Running& r) { return r.pid == pid; });
  }

  std::vector<Running> running_;
};

// The `git daemon` processes still serving a repository under `dir` (every serve's daemon
// exports its repository with --base-path= its parent directory).
std::vector<std::string> daemons_under(const std::string& dir) {
  std::vector<std::string> found;
  const std::string needle = "--base-path=" + dir;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/proc", ec)) {
    std::string pid = e.path().filename().string();
    if (pid.empty() || !std::all_of(pid.begin(), pid.end(), [](char c) { return c >= '0' && c <= '9'; })) continue;
    std::string cmd;
    try {
      cmd = bench::read_file(e.path().string() + "/cmdline");
    } catch (const bench::Error&) {
      continue;  // gone meanwhile
    }
    std::replace(cmd.begin(), cmd.end(), '\0', ' ');
    if (cmd.find("daemon") != std::string::npos && cmd.find(needle) != std::string::npos)
      found.push_back(pid + ": " + cmd);
  }
  return found;
}

std::string loadavg() { return bench::chomp(bench::read_file("/proc/loadavg")); }

nlohmann::json parse_json(const std::string& text, const std::string& what) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw bench::Error(fmt::format("cannot read {}'s JSON ({}): {}", what, e.what(), text));
  }
}

// One robot of the tender part: its foray of the street, recorded into a fresh map.
void make_robot(const std::string& xmap, const bench::TempDir& tmp, const std::string& name, const char* condition,
                uint64_t seed, uint64_t frames) {
  const std::string foray = tmp / (name + "-foray"), repo = tmp / (name + ".xmap");
  std::vector<std::string> f = {xmap, "world", "foray", "-q", "--world", tmp / "world", "--street", kStreet,
                                "--condition", condition, "--seed", std::to_string(seed), "--out", foray};
  if (frames) {
    f.push_back("--frames");
    f.push_back(std::to_string(frames));
  }
  bench::run_ok({.argv = f});
  bench::run_ok({.argv = {xmap, "init", "--agent", name, repo}});
  std::string out = bench::run_ok({.argv = bench::xmap_argv(xmap, repo, {"record", "--json", "--seed",
                                                                         std::to_string(1000 + seed), "--frames",
                                                                         foray + "/frames", "--depth", foray + "/depth",
                                                                         "--calib", foray + "/calib.yml", "--odometry",
                                                                         foray + "/odometry.txt", "--labels",
                                                                         foray + "/labels.txt"}),
                                    .capture = true})
                        .out;
  uint64_t inserted = parse_json(out, name + "'s record").value("inserted", uint64_t(0));
  if (inserted == 0) throw bench::Error(fmt::format("{}'s foray recorded no node", name));
  fmt::print("  {:<9} {:<9} foray seed {}: {} nodes\n", name, condition, seed, inserted);
  std::filesystem::remove_all(foray);
}

struct Round {
  double tendering = 0, sellers = 0;  // the round, the slowest seller's own seconds
  uint64_t sample_nodes = 0, sample_bytes = 0, localised = 0, purchases = 0, bytes_bought = 0;
  double overhead() const { return tendering - sellers; }
};

Round trade_round(const std::string& xmap, const std::string& buyer, const std::vector<Endpoint>& sellers,
                  uint64_t budget, bool show_command) {
  std::vector<std::string> cmd = {xmap, "-C", buyer, "trade"};
  for (const Endpoint& e : sellers) cmd.push_back(e.market);
  cmd.insert(cmd.end(), {"--strategy", "all", "--json"});
  if (budget) cmd.insert(cmd.end(), {"--budget", std::to_string(budget)});
  if (show_command) fmt::print("  + {}\n", bench::join(cmd));
  nlohmann::json j = parse_json(bench::run_ok({.argv = cmd, .capture = true}).out, "xmap trade");
  Round r;
  try {
    r.tendering = j.at("states").at("tendering").at("seconds").get<double>();
    r.sample_nodes = j.at("sample").at("nodes").get<uint64_t>();
    r.sample_bytes = j.at("sample").at("bytes").get<uint64_t>();
    std::set<std::string> answered;
    for (const nlohmann::json& o : j.at("offers")) {
      if (o.contains("error"))
        throw bench::Error(fmt::format("{} refused the tender: {}", o.at("peer").get<std::string>(),
                                       o.at("error").get<std::string>()));
      answered.insert(o.at("seller").get<std::string>());
      r.sellers = std::max(r.sellers, o.at("seconds").get<double>());
      r.localised += o.at("localised").get<uint64_t>();
    }
    if (answered.size() != sellers.size())
      throw bench::Error(fmt::format("{} of {} sellers made an offer", answered.size(), sellers.size()));
    for (const nlohmann::json& p : j.at("purchases")) {
      ++r.purchases;
      r.bytes_bought += p.at("bytes").get<uint64_t>();
    }
  } catch (const nlohmann::json::exception& e) {
    throw bench::Error(fmt::format("xmap trade's JSON lacks what the benchmark reads: {}", e.what()));
  }
  if (r.sample_nodes == 0) throw bench::Error("the buyer's sample holds no node: nothing to localise (raise --budget)");
  return r;
}

struct Tender {
  std::vector<Round> rounds;
  double median = 0, max = 0;
};

Tender tender_part(const std::string& xmap, const bench::TempDir& tmp, uint64_t sellers, uint64_t frames, int reps,
                   uint64_t budget) {
  fmt::print("\n## tender: {} sellers on 127.0.0.1, {} rounds of xmap trade --strategy all\n", sellers, reps);
  const bench::Clock::time_point t0 = bench::Clock::now();
  bench::write_file(tmp / "catalogue", kCatalogue);
  bench::run_ok(
      {.argv = {xmap, "world", "make", "--out", tmp / "world", "--catalogue", tmp / "catalogue", "--seed", "1"}});
  make_robot(xmap, tmp, "buyer", "day", 1, frames);
  for (uint64_t i = 0; i < sellers; ++i)
    make_robot(xmap, tmp, fmt::format("seller-{}", i + 1), kConditions[i % kConditions.size()], 2 + i, frames);
  fmt::print("  world, forays and maps made in {:.1f} s\n", bench::since(t0));

  Serves serves;
  std::vector<Endpoint> ends;
  for (uint64_t i = 0; i < sellers; ++i) {
    std::string name = fmt::format("seller-{}", i + 1);
    ends.push_back(serves.start(xmap, tmp / (name + ".xmap"), tmp.path(), name));
  }
  // A serve publishes its products on its first request; that happens once per map version,
  // not per tender, so it is done here, before the rounds.
  for (const Endpoint& e : ends) {
    nlohmann::json c = parse_json(
        bench::run_ok({.argv = {xmap, "market", "catalogue", e.market, "--json"}, .capture = true}).out, "catalogue");
    if (!c.contains("products") || c["products"].empty())
      throw bench::Error(fmt::format("{} sells nothing", e.agent));
  }

  Tender t;
  fmt::print("  load average before the rounds: {}\n", loadavg());
  fmt::print("  {:>5} {:>7} {:>9} {:>13} {:>13} {:>13} {:>10} {:>14}\n", "round", "sample", "localised", "tendering ms",
             "slowest ms", "overhead ms", "purchases", "bytes bought");
  for (int i = 0; i < reps; ++i) {
    // Every round trades from the buyer as its foray left it (a copy made untimed), so that each
    // tenders the same sample: after a trade Γ_M has superseded most of the buyer's own nodes by
    // the sellers', and a later trade would sample only the few left live.
    const std::string buyer = tmp / fmt::format("buyer-{}.xmap", i + 1);
    bench::run_ok({.argv = {"cp", "-a", tmp / "buyer.xmap", buyer}});
    Round r = trade_round(xmap, buyer, ends, budget, i == 0);
    std::filesystem::remove_all(buyer);
    fmt::print("  {:>5} {:>7} {:>9} {:>13.2f} {:>13.2f} {:>13.2f} {:>10} {:>14}\n", i + 1,
               fmt::format("{}/{}B", r.sample_nodes, r.sample_bytes), r.localised, r.tendering * 1e3, r.sellers * 1e3,
               r.overhead() * 1e3, r.purchases, r.bytes_bought);
    t.rounds.push_back(r);
  }
  fmt::print("  load average after the rounds: {}\n", loadavg());
  serves.stop();
  std::vector<double> overheads;
  for (const Round& r : t.rounds) overheads.push_back(r.overhead());
  t.median = bench::median(overheads);
  t.max = *std::max_element(overheads.begin(), overheads.end());
  return t;
}

// The ids of every object `repo` holds, reachable or not.
std::set<std::string> all_objects(const std::string& repo) {
  std::string out = bench::run_ok({.argv = bench::git_argv(repo, {"cat-file", "--batch-all-objects",
                                                                  "--batch-check=%(objectname)"}),
                                   .capture = true})
                        .out;
  std::set<std::string> ids;
  std::istringstream in(out);
  for (std::string id; in >> id;) ids.insert(id);
  return ids;
}

// Sizes of the objects reachable from `commit` in `repo` that are not in `held`.
bench::ObjectSizes new_objects(const std::string& repo, const std::string& commit,
                               const std::set<std::string>& held, const std::string& scratch) {
  std::string listed =
      bench::run_ok({.argv = bench::git_argv(repo, {"rev-list", "--objects", "--no-object-names", commit}),
                     .capture = true})
          .out;
  std::string wanted;
  std::istringstream in(listed);
  for (std::string id; in >> id;)
    if (!held.count(id)) wanted += id + "\n";
  const std::string list = scratch + "/new-objects.txt";
  bench::write_file(list, wanted);
  bench::ObjectSizes s = bench::describe_objects(repo, list);
  std::filesystem::remove(list);
  return s;
}

struct Purchase {
  uint64_t bytes = 0, objects = 0, nodes = 0;
  double seconds = 0;
  bench::ObjectSizes brought;
  uint64_t git_pack = 0;  // reference: git pack-objects of the same range on the seller
  double ratio() const { return double(bytes) / double(brought.size); }
};

Purchase purchase_part(const std::string& xmap, const bench::TempDir& tmp, uint64_t nodes) {
  const uint64_t others = std::max<uint64_t>(1, nodes / 10);
  fmt::print("\n## purchase: a product of {} nodes of {} x {}-byte descriptors (and another of {}) over git://\n",
             nodes, kDescriptorCount, kDescriptorSize, others);
  const std::string shop = tmp / "shop.xmap", customer = tmp / "customer.xmap";
  const bench::Clock::time_point t0 = bench::Clock::now();
  bench::run_ok({.argv = {xmap, "init", "--agent", "shop", shop}});
  bench::run_ok({.argv = {xmap, "init", "--agent", "customer", customer}});
  {
    std::mt19937_64 rng(5);
    std::string text;
    for (uint64_t i = 0; i < nodes + others; ++i) {
      xmap::Node n = bench::random_node(rng, kDescriptorSize, kDescriptorCount, true);
      n.agent = "shop";
      n.time = double(i);
      n.product = std::string(i < nodes ? kProduct : kOtherProduct);
      bench::append_jsonl(n, text);
    }
    std::string file = tmp / "shop.jsonl";
    bench::write_file(file, text);
    bench::run_ok({.argv = bench::xmap_argv(xmap, shop, {"record", "--nodes", file})});
    std::filesystem::remove(file);
  }
  fmt::print("  maps made in {:.1f} s\n", bench::since(t0));

  Serves serves;
  Endpoint e = serves.start(xmap, shop, tmp.path(), "shop");
  nlohmann::json c = parse_json(
      bench::run_ok({.argv = {xmap, "market", "catalogue", e.market, "--json"}, .capture = true}).out, "catalogue");
  std::string commit;
  for (const nlohmann::json& p : c.value("products", nlohmann::json::array()))
    if (p.value("product", "") == kProduct) {
      commit = p.value("commit", "");
      if (p.value("nodes", uint64_t(0)) != nodes)
        throw bench::Error(fmt::format("the catalogue says {} holds {} nodes, not {}", kProduct,
                                       p.value("nodes", uint64_t(0)), nodes));
    }
  if (commit.empty()) throw bench::Error(fmt::format("the shop does not sell {}", kProduct));

  Purchase p;
  // For reference: the pack git itself would send a buyer that holds the root commit.
  {
    std::string root = bench::chomp(
        bench::run_ok({.argv = bench::git_argv(shop, {"rev-list", "--max-parents=0", commit}), .capture = true}).out);
    std::string input = tmp / "revs.txt", pack = tmp / "ref.pack";
    bench::write_file(input, fmt::format("{}\n^{}\n", commit, root));
    bench::run_ok({.argv = bench::git_argv(shop, {"pack-objects", "--revs", "--thin", "--stdout", "-q"}),
                   .stdin_path = input,
                   .stdout_path = pack});
    p.git_pack = std::filesystem::file_size(pack);
    std::filesystem::remove(pack);
    std::filesystem::remove(input);
  }

  const std::set<std::string> held = all_objects(customer);
  std::vector<std::string> cmd =
      bench::xmap_argv(xmap, customer, {"market", "buy", e.market, std::string(kProduct), "--json"});
  fmt::print("  + {}\n", bench::join(cmd));
  bench::RunResult r = bench::run_ok({.argv = cmd, .capture = true});
  fmt::print("    {}", r.out);
  p.seconds = r.seconds;
  nlohmann::json j = parse_json(r.out, "xmap market buy");
  try {
    p.bytes = j.at("bytes").get<uint64_t>();
    p.objects = j.at("objects").get<uint64_t>();
    p.nodes = j.at("nodes").get<uint64_t>();
    if (j.at("commit").get<std::string>() != commit)
      throw bench::Error(fmt::format("bought {}, the catalogue sells {}", j.at("commit").get<std::string>(), commit));
  } catch (const nlohmann::json::exception& ex) {
    throw bench::Error(fmt::format("xmap market buy's JSON lacks what the benchmark reads: {}", ex.what()));
  }
  serves.stop();
  if (p.nodes != nodes) throw bench::Error(fmt::format("the purchase received {} nodes, not {}", p.nodes, nodes));
  p.brought = new_objects(customer, commit, held, tmp.path());

  fmt::print("  objects the purchase brought (git -C buyer rev-list --objects {} minus what it held before):\n",
             commit.substr(0, 12));
  fmt::print("    {:<8} {:>8} {:>16} {:>16}\n", "type", "objects", "uncompressed", "packed in buyer");
  for (const auto& [type, t] : p.brought.by_type) fmt::print("    {:<8} {:>8} {:>16} {:>16}\n", type, t[0], t[1], t[2]);
  fmt::print("    {:<8} {:>8} {:>16} {:>16}\n", "total", p.brought.count, p.brought.size, p.brought.disk);
  fmt::print("  reference: git -C seller pack-objects --revs --thin --stdout ROOT..{}: {} B ({:.4f}x uncompressed)\n",
             commit.substr(0, 12), p.git_pack, double(p.git_pack) / double(p.brought.size));
  if (p.objects != p.brought.count)
    fmt::print("  note: the purchase says it received {} objects, {} were new\n", p.objects, p.brought.count);
  return p;
}

int run(int argc, char** argv) {
  // --budget is this program's own option; the rest is the benchmarks' common command line.
  uint64_t budget = 0;
  std::vector<char*> rest;
  for (int i = 0; i < argc; ++i) {
    std::string_view s = argv[i];
    if (i > 0 && s.starts_with("--budget=")) {
      std::string_view v = s.substr(9);
      auto [ptr, ec] = std::from_chars(v.data(), v.data() + v.size(), budget);
      if (ec != std::errc() || ptr != v.data() + v.size() || budget == 0) {
        fmt::print(stderr, "error: '{}' is not a budget in bytes\n{}", v, kUsage);
        return bench::kExitError;
      }
      continue;
    }
    rest.push_back(argv[i]);
  }
  bench::Args args = bench::parse_args(static_cast<int>(rest.size()), rest.data(), kUsage, 3);
  const uint64_t sellers = args.size(0, 5), nodes = args.size(1, 1000), frames = args.size(2, 0);
  const int reps = args.reps_or(10);
  const std::string xmap = bench::xmap_binary(args);
  for (size_t i = 0; i < kMaxServes; ++i) g_serve_pids[i] = -1;
  bench::TempDir tmp(args.keep);
  bench::isolate_environment(tmp.path());
  ::setenv("GIT_COMMITTER_DATE", kDate, 1);
  ::setenv("GIT_AUTHOR_DATE", kDate, 1);
  const std::string canonical_tmp = std::filesystem::canonical(tmp.path()).string();

  fmt::print("bench_market: {} sellers, {} tender rounds; a product of {} nodes\n", sellers, reps, nodes);
  fmt::print("  xmap: {}\n", xmap);
  Tender t = tender_part(xmap, tmp, sellers, frames, reps, budget);
  Purchase p = purchase_part(xmap, tmp, nodes);

  std::vector<std::string> left = daemons_under(canonical_tmp);
  if (!left.empty())
    throw bench::Error(fmt::format("git daemon still running after its serve stopped: {}", left.front()));

  fmt::print("\n");
  fmt::print("ratio: tender round overhead over the slowest seller's localisation: median {:.2f} ms, max {:.2f} ms "
             "over {} rounds (target <= {:.0f} ms)\n",
             t.median * 1e3, t.max * 1e3, t.rounds.size(), kOverheadTarget * 1e3);
  fmt::print("ratio: bytes received / uncompressed objects brought = {:.4f}x (target <= {:.2f}x); "
             "/ as packed in the buyer = {:.4f}x (reference)\n",
             p.ratio(), kBytesTarget, double(p.bytes) / double(p.brought.disk));
  const bool tender_ok = t.median <= kOverheadTarget, bytes_ok = p.ratio() <= kBytesTarget;
  fmt::print("{}: a tender round with {} sellers took {:.2f} ms over the slowest seller's own time (median of {}; "
             "max {:.2f} ms, every round within target: {})\n",
             tender_ok ? "PASS" : "FAIL", sellers, t.median * 1e3, t.rounds.size(), t.max * 1e3,
             t.max <= kOverheadTarget ? "yes" : "no");
  fmt::print("{}: a {}-node purchase received {} B for {} B of new objects ({:.4f}x), {} nodes in {:.3f} s\n",
             bytes_ok ? "PASS" : "FAIL", nodes, p.bytes, p.brought.size, p.ratio(), p.nodes, p.seconds);
  const bool pass = tender_ok && bytes_ok;
  fmt::print("{}: bench_market\n", pass ? "PASS" : "FAIL");
  return pass ? bench::kExitPass : bench::kExitFail;
}

}  // namespace

int main(int argc, char** argv) { return bench::guarded_main(argc, argv, run); }
