// xmap fleet: whole fleets as exactly repeatable state machines (Sections VII and VIII).
//
// `xmap fleet run FLEET.yaml --out DIR` is the coordinator. It plans the experiment (a pool of
// logs per street, and for each trial which robot drives which log in each round), computes
// each log's features once (cache), then for every trial and arm makes one repository per
// robot and starts one `xmap fleet robot` process per robot. Robots share nothing but the
// network: each serves its map with its own `xmap serve --published` (git daemon plus the
// market endpoint) behind a delaying, counting proxy, and trades with `xmap trade`. The
// coordinator's only part in a run is the board: robots publish (state, semaphore) to it and
// enter a state only when it says so (xmap/fleet/board.h). Results go to CSV files, plots and a
// report under DIR.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <numeric>
#include <set>
#include <sstream>
#include <thread>

#include "market.h"
#include "process.h"
#include "plot.h"
#include "vision.h"
#include "xmap/fleet/board.h"
#include "xmap/fleet/cache.h"
#include "xmap/fleet/config.h"
#include "xmap/fleet/plan.h"
#include "xmap/net/proxy.h"
#include "xmap/rng.h"
#include "xmap/storage/live.h"
#include "xmap/world/world.h"

namespace xmap::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kPathJoin = "/fleet/v1/join";
constexpr const char* kPathPeers = "/fleet/v1/peers";
constexpr const char* kPathEnter = "/fleet/v1/enter";
constexpr const char* kPathExit = "/fleet/v1/exit";
constexpr const char* kPathFinal = "/fleet/v1/final";
constexpr const char* kPathFail = "/fleet/v1/fail";
// Commit times are the fleet's clock, not the machine's: round k of a run starts at this epoch
// plus k hours (mapping at +0, trading at +30 min), so that commit ids repeat exactly.
constexpr int64_t kEpoch = 1700000000;

struct FleetArgs {
  std::string file, out, cache;
  std::optional<uint64_t> seed;
  std::optional<size_t> trials;
  std::optional<unsigned> latency;
  unsigned jobs = 0;
  bool force = false;
  // robot
  std::string board, name, run;
};

// ---- processes -----------------------------------------------------------------------------

// CPU seconds a process and its reaped children have used (/proc/PID/stat), 0 when gone.
double proc_cpu(pid_t pid, bool children) {
  std::ifstream f(fmt::format("/proc/{}/stat", pid));
  std::string s((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  size_t close = s.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream in(s.substr(close + 2));
  std::vector<std::string> fields;
  for (std::string x; in >> x;) fields.push_back(x);
  // After the name: state(3) ... utime(14) stime(15) cutime(16) cstime(17), 1-based.
  if (fields.size() < 15) return 0;
  double ticks = double(::sysconf(_SC_CLK_TCK));
  double t = std::stod(fields[11]) + std::stod(fields[12]);
  if (children) t += std::stod(fields[13]) + std::stod(fields[14]);
  return t / ticks;
}

std::vector<pid_t> proc_children(pid_t pid) {
  std::vector<pid_t> out;
  std::error_code ec;
  for (const auto& task : fs::directory_iterator(fmt::format("/proc/{}/task", pid), ec)) {
    std::ifstream f(task.path() / "children");
    for (pid_t c; f >> c;) out.push_back(c);
  }
  return out;
}

// ---- the board over HTTP -------------------------------------------------------------------

Result<json> post(net::Client& c, const char* path, const json& body) {
  XMAP_ASSIGN(net::Reply r, c.post(path, body.dump(), "application/json"));
  return net::parse_json(r.body);
}

// Posts until the board answers {"go": true} (or "ready"); errors end it.
Result<json> post_until(net::Client& c, const char* path, const json& body, const char* key, int timeout_s = 3600) {
  auto until = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_s);
  int failures = 0;
  for (;;) {
    auto r = post(c, path, body);
    if (!r.ok()) {
      if (++failures > 50) return r.status().with_context("the fleet's board: ");
    } else {
      failures = 0;
      if (r->contains("error")) return Error(Code::invalid, "the fleet's board: {}", (*r)["error"].get<std::string>());
      if (r->value(key, false)) return r;
    }
    if (std::chrono::steady_clock::now() > until) return Error(Code::io, "the fleet's board kept {} waiting", path);
    std::this_thread::sleep_for(std::chrono::milliseconds(r.ok() ? 5 : 100));
  }
}

// ---- the robot -----------------------------------------------------------------------------

size_t live_nodes(const Repository& repo, const Oid& tree) {
  size_t n = 0;
  (void)repo.for_each(tree, EntryKind::node, [&](const Uuid&, const Oid&) {
    ++n;
    return Status::Ok();
  });
  return n;
}

std::string date_env(int64_t t) { return fmt::format("@{} +0000", t); }

// Runs git with `args`, output appended to `log`; Code::io quoting the log when it fails.
Status git(const std::vector<std::string>& args, const std::string& log) {
  XMAP_ASSIGN(std::string program, find_program("git"));
  std::vector<std::string> argv = {program};
  argv.insert(argv.end(), args.begin(), args.end());
  XMAP_ASSIGN(Finished f, run(argv, "", {}, log));
  if (f.code != 0) return Error(Code::io, "'git {}' exited {}:{}", fmt::join(args, " "), f.code, tail_of(log));
  return Status::Ok();
}

// One foray driven from its cached features, recorded by EBN: the mapping state.
Result<json> map_foray(const std::string& repo_dir, const json& round, const std::string& agent, uint64_t seed) {
  double c0 = process_cpu_seconds();
  auto w0 = std::chrono::steady_clock::now();
  XMAP_ASSIGN(Repository repo, Repository::open(repo_dir));  // afresh: trades packed objects since
  XMAP_ASSIGN(fleet::CachedLog log, fleet::read_log(round.at("cache").get<std::string>()));
  XMAP_ASSIGN(Oid head, repo.head());
  XMAP_ASSIGN(CommitInfo info, repo.read_commit(head));
  XMAP_ASSIGN(std::unique_ptr<vision::Localiser> loc, repo_localiser(repo, info.tree));
  vision::ExperienceOptions eo;
  eo.agent = agent;
  eo.seed = seed;
  vision::Foray foray(*loc, eo, live_neighbours(repo, info.tree));
  size_t localised = 0, added = 0;
  double metres = 0;
  // Drop-outs as the paper counts failures: from the last frame localised against the map to
  // the next one, over stretches with at least one frame that was not (the run from the start
  // and the one to the end included). Frames that localise in a row are no failure, however
  // far apart they are.
  std::vector<double> dropouts;
  double blind = 0;
  bool failing = false;
  for (size_t i = 0; i < log.frames.size(); ++i) {
    vision::FrameOutcome o = foray.step(fleet::foray_frame(log.frames[i], *loc, i));
    localised += o.localisation.ok;
    added += o.added;
    metres += o.travelled;
    blind += o.travelled;
    if (o.localisation.ok) {
      if (failing) dropouts.push_back(blind);
      failing = false;
      blind = 0;
    } else {
      failing = true;
    }
  }
  if (failing) dropouts.push_back(blind);
  PatchInput patch = foray.patch();
  Oid new_head = head;
  if (!patch.empty()) {
    PatchOptions po;
    po.agent = agent;
    po.subject = fmt::format("Foray {} ({}, {})", log.spec.id, log.spec.street, log.spec.condition);
    po.time = round.at("time").get<int64_t>();
    XMAP_ASSIGN(PatchResult r, record_patch(repo, patch, log.spec.id, po));
    new_head = r.commit.id;
  }
  XMAP_ASSIGN(CommitInfo after, repo.read_commit(new_head));
  json j = {{"frames", log.frames.size()},
            {"localised", localised},
            {"added", added},
            {"metres", metres},
            {"map_nodes", live_nodes(repo, after.tree)},
            {"dropouts", dropouts},
            {"head", new_head.hex()},
            // Where the robot is when it trades: the product of its last frame (CURRENT).
            {"product", log.frames.empty() ? std::string() : log.frames.back().product},
            {"cpu_seconds", process_cpu_seconds() - c0},
            {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count()}};
  return j;
}

struct Serving {
  pid_t serve = 0;
  std::unique_ptr<net::TcpProxy> market, git;
  std::string address;  // HOST:PORT peers reach the market endpoint at (the proxy)
  double cpu() const {
    if (serve <= 0) return 0;
    double t = proc_cpu(serve, true);
    for (pid_t d : proc_children(serve)) t += proc_cpu(d, true);  // git daemon and its upload-packs
    return t;
  }
  json counters() const {
    return {{"bytes_sent", market ? market->bytes_down() + git->bytes_down() : 0},
            {"bytes_received", market ? market->bytes_up() + git->bytes_up() : 0},
            {"connections", market ? market->connections() + git->connections() : 0},
            {"cpu_seconds", cpu()}};
  }
};

Result<Serving> start_serving(const json& plan, const std::string& log_dir) {
  Serving s;
  const std::string repo = plan.at("shop").get<std::string>();
  const std::string host = plan.at("listen").get<std::string>();
  const std::string name = plan.at("robot").get<std::string>();
  const auto delay = std::chrono::milliseconds(plan.at("latency_ms").get<unsigned>());
  XMAP_ASSIGN(uint16_t git_port, free_port(host));
  XMAP_ASSIGN(s.git, net::TcpProxy::start(git_port, delay, host));
  std::string ready = (fs::path(log_dir) / (name + ".ready")).string();
  std::error_code ec;
  fs::remove(ready, ec);
  std::string url = fmt::format("git://{}:{}/{}", host, s.git->port(), fs::path(repo).filename().string());
  std::vector<std::string> argv = {(executable_dir() / "xmap").string(), "-C", repo, "serve", "--published",
                                   "--listen", host + ":0", "--git-port", std::to_string(git_port),
                                   "--git-url", url, "--ready-file", ready, "--agent", name, "--timeout", "60000",
                                   "--log", (fs::path(log_dir) / (name + ".serve.log")).string()};
  XMAP_ASSIGN(s.serve, spawn(argv, "", {}, (fs::path(log_dir) / (name + ".serve.out")).string()));
  for (int i = 0; i < 600 && !fs::exists(ready, ec); ++i) {
    int status = 0;
    if (::waitpid(s.serve, &status, WNOHANG) == s.serve) {
      s.serve = 0;
      return Error(Code::io, "xmap serve exited at start:{}", tail_of((fs::path(log_dir) / (name + ".serve.out")).string()));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  XMAP_ASSIGN(std::string line, read_file(ready, 4096));
  XMAP_ASSIGN(json r, net::parse_json(line));
  XMAP_ASSIGN(PeerAddress m, parse_peer(r.at("market").get<std::string>()));
  XMAP_ASSIGN(s.market, net::TcpProxy::start(m.port, delay, host));
  s.address = fmt::format("{}:{}", host, s.market->port());
  return s;
}

void stop_serving(Serving& s) {
  if (s.serve > 0) {
    ::kill(s.serve, SIGTERM);
    wait_for(s.serve);
    s.serve = 0;
  }
  if (s.market) s.market->stop();
  if (s.git) s.git->stop();
}

// The trading state: xmap trade against the peers, as a user would run it.
// `tag` names its output file; it runs at `offset` seconds into round k of the fleet's clock.
Result<json> trade(const json& plan, const std::vector<std::string>& peers, size_t k, const std::string& log_dir,
                   const char* tag, int64_t offset, const std::string& product = "") {
  const json& t = plan.at("trade");
  const std::string name = plan.at("robot").get<std::string>();
  std::vector<std::string> argv = {(executable_dir() / "xmap").string(), "-C", plan.at("repo").get<std::string>(),
                                   "trade"};
  argv.insert(argv.end(), peers.begin(), peers.end());
  auto opt = [&](const char* flag, const std::string& v) {
    argv.push_back(flag);
    argv.push_back(v);
  };
  opt("--strategy", plan.at("strategy").get<std::string>());
  opt("--seed", std::to_string(plan.at("seed").get<uint64_t>() + k));
  opt("--agent", name);
  opt("--budget", std::to_string(t.at("budget").get<size_t>()));
  opt("--epsilon", fmt::format("{}", t.at("epsilon").get<double>()));
  opt("--exploit", t.at("exploit").get<std::string>());
  opt("--timeout", "60000");
  if (t.at("max_features").get<unsigned>()) opt("--max-features", std::to_string(t.at("max_features").get<unsigned>()));
  if (!t.at("shopping").get<std::string>().empty()) {
    opt("--shopping", t.at("shopping").get<std::string>());
    opt("--window", std::to_string(t.at("window").get<unsigned>()));
    if (!product.empty()) opt("--product", product);
  }
  argv.push_back("--json");
  std::string out = (fs::path(log_dir) / fmt::format("{}.{}-{}.json", name, tag, k)).string();
  std::error_code ec;
  fs::remove(out, ec);
  int64_t time = plan.at("rounds")[k].at("time").get<int64_t>() + offset;
  auto w0 = std::chrono::steady_clock::now();
  XMAP_ASSIGN(Finished f, run(argv, "", {"GIT_COMMITTER_DATE=" + date_env(time), "GIT_AUTHOR_DATE=" + date_env(time)}, out));
  double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  if (f.code != 0) return Error(Code::io, "xmap trade exited {}:{}", f.code, tail_of(out));
  // The JSON is the last line (warnings come before it on stderr, merged).
  std::ifstream in(out);
  std::string last;
  for (std::string l; std::getline(in, l);)
    if (!l.empty() && l[0] == '{') last = l;
  XMAP_ASSIGN(json j, net::parse_json(last));
  json r = {{"trade", j}, {"cpu_seconds", f.cpu_seconds}, {"seconds", wall}};
  return r;
}

// Publishing: what peers may buy from this robot in the next trading state, copied into its
// shop, the repository its server serves. Peers never see the working repository, where this
// robot's own trades merge while theirs run, so what a buyer gets (down to the bytes git sends)
// depends only on what was published at the barrier, never on the order the round's trades ran in.
Status publish_to_shop(const json& plan, const ProductPolicy& policy, const std::string& log_dir, int64_t time) {
  const std::string work_dir = plan.at("repo").get<std::string>(), shop_dir = plan.at("shop").get<std::string>();
  const std::string agent = plan.at("robot").get<std::string>();
  XMAP_ASSIGN(Repository work, Repository::open(work_dir));
  XMAP_TRY(book_sales(work, shop_dir, agent, time));
  XMAP_ASSIGN(auto ledger, work.read_ref(kLedgerRef));
  if (!ledger) {  // a ledger from the start: the shop's refs are the same in every round
    Signature who{agent, agent + "@xmap", time, 0};
    XMAP_TRY(update_ledger(work, who, "opened", [](Ledger&) { return Status::Ok(); }).status());
  }
  std::string log = (fs::path(log_dir) / (agent + ".publish.log")).string();
  // The working repository packs on one thread (init_repo), so the shop's packs, and the
  // deltas the shop then serves, do not depend on thread timing.
  XMAP_TRY(git({"-C", shop_dir, "fetch", "--quiet", "--no-tags", "--no-write-fetch-head", work_dir,
                std::string("+HEAD:") + kPublishedHeadRef, std::string("+") + kLedgerRef + ":" + kPublishedLedgerRef},
               log));
  XMAP_ASSIGN(Repository shop, Repository::open(shop_dir));
  XMAP_ASSIGN(auto head, shop.read_ref(kPublishedHeadRef));
  if (!head) return Error(Code::io, "the shop '{}' has no {}", shop_dir, kPublishedHeadRef);
  XMAP_ASSIGN(Catalogue c, own_catalogue(shop, policy, agent, *head));
  (void)c;
  return Status::Ok();
}

int run_robot(Context& ctx, const FleetArgs& a) {
  ::signal(SIGPIPE, SIG_IGN);
  XMAP_ASSIGN_OR_REPORT(PeerAddress b, parse_peer(a.board));
  net::Limits limits;
  limits.read_timeout = limits.write_timeout = std::chrono::milliseconds(60000);
  limits.max_response_bytes = 64 << 20;
  net::Client board(b.host, b.port, limits);
  // Every request names the run, so that a robot left over from another run (on a host the
  // coordinator reaches only through its launch command) is refused rather than joining this one.
  auto fail = [&](const Status& s) {
    (void)post(board, kPathFail, {{"robot", a.name}, {"run", a.run}, {"error", s.message()}});
    return report(ctx, s);
  };
  auto joined = post_until(board, kPathJoin, {{"robot", a.name}, {"run", a.run}}, "ready");
  if (!joined.ok()) return report(ctx, joined.status());
  const json plan = (*joined)["plan"];
  const std::string repo_dir = plan.at("repo").get<std::string>();
  const std::string log_dir = plan.at("logs").get<std::string>();
  const bool trades = !plan.at("strategy").get<std::string>().empty();
  // CENTRAL: no shop and no server of its own; it pushes to and pulls from the fleet's one
  // git server (the coordinator's), in its publishing and trading states.
  const std::string central = plan.value("central", "");
  const bool serves = trades && central.empty();
  const size_t rounds = plan.at("rounds").size();
  auto repo = Repository::open(repo_dir);
  if (!repo.ok()) return fail(repo.status());
  auto policy = repo_product_policy(*repo);
  if (!policy.ok()) return fail(policy.status());

  Serving serving;
  std::vector<std::string> peers;
  if (serves) {
    if (Status p = publish_to_shop(plan, **policy, log_dir, kEpoch - 1800); !p.ok()) return fail(p);
    auto s = start_serving(plan, log_dir);
    if (!s.ok()) return fail(s.status());
    serving = std::move(s).value();
    auto all = post_until(board, kPathPeers, {{"robot", a.name}, {"run", a.run}, {"market", serving.address}}, "ready");
    if (!all.ok()) {
      stop_serving(serving);
      return fail(all.status());
    }
    for (const auto& [robot, address] : (*all)["peers"].items())
      if (robot != a.name) peers.push_back(address.get<std::string>());
  }
  auto step = [&](fleet::State s, size_t k, const std::function<Result<json>()>& body) -> Status {
    json id = {{"robot", a.name}, {"run", a.run}, {"state", fleet::state_name(s)}, {"semaphore", k}};
    XMAP_TRY(post_until(board, kPathEnter, id, "go").status());
    XMAP_ASSIGN(json r, body());
    json e = id;
    e["report"] = r;
    XMAP_TRY(post_until(board, kPathExit, e, "go").status());
    return Status::Ok();
  };
  json served_before = serving.counters();
  auto served_delta = [&] {
    json now = serving.counters();
    json d = {{"bytes_sent", now["bytes_sent"].get<uint64_t>() - served_before["bytes_sent"].get<uint64_t>()},
              {"bytes_received", now["bytes_received"].get<uint64_t>() - served_before["bytes_received"].get<uint64_t>()},
              {"connections", now["connections"].get<uint64_t>() - served_before["connections"].get<uint64_t>()},
              {"cpu_seconds", now["cpu_seconds"].get<double>() - served_before["cpu_seconds"].get<double>()}};
    served_before = now;
    return d;
  };
  std::string product;  // where the robot stopped mapping this round
  for (size_t k = 0; k < rounds; ++k) {
    const json& round = plan.at("rounds")[k];
    Status s = step(fleet::State::mapping, k, [&]() -> Result<json> {
      // Entered after every robot left the last round's trading: what this robot served in
      // that round is complete now.
      json served = served_delta();
      XMAP_ASSIGN(json r, map_foray(repo_dir, round, a.name, plan.at("seed").get<uint64_t>() * 1000003 + k));
      r["served_before"] = served;
      product = r.value("product", "");
      return r;
    });
    if (s.ok())
      s = step(fleet::State::publishing, k, [&]() -> Result<json> {
        if (!trades) return json::object();
        // CENTRAL pushes its foray here, robot after robot (the board serialises this state),
        // merging what those before it pushed.
        if (!central.empty()) return trade(plan, {central}, k, log_dir, "push", 900);
        XMAP_TRY(publish_to_shop(plan, **policy, log_dir, round.at("time").get<int64_t>() + 900));
        return json::object();
      });
    if (s.ok())
      s = step(fleet::State::trading, k, [&]() -> Result<json> {
        if (!trades) return json::object();
        // CENTRAL pulls what every robot pushed (a fast-forward: the server's branch descends
        // from this robot's push).
        XMAP_ASSIGN(json r, central.empty() ? trade(plan, peers, k, log_dir, "trade", 1800, product)
                                            : trade(plan, {central}, k, log_dir, "pull", 1800));
        XMAP_ASSIGN(Repository fresh, Repository::open(repo_dir));
        XMAP_ASSIGN(Oid head, fresh.head());
        XMAP_ASSIGN(CommitInfo info, fresh.read_commit(head));
        r["head"] = head.hex();
        r["map_nodes"] = live_nodes(fresh, info.tree);
        return r;
      });
    if (!s.ok()) {
      stop_serving(serving);
      return fail(s);
    }
  }
  // The last round's serving is complete once every robot has left its trading.
  auto fin = post_until(board, kPathFinal, {{"robot", a.name}, {"run", a.run}}, "go");
  json served = served_delta();
  stop_serving(serving);
  if (!fin.ok()) return report(ctx, fin.status());
  (void)post(board, kPathFinal, {{"robot", a.name}, {"run", a.run}, {"served", served}});
  return kExitOk;
}

// ---- the coordinator -----------------------------------------------------------------------

// What the board holds for one run (one trial of one arm).
struct RunBoard {
  std::string id;  // "trial-T/ARM": the --run its robots are started with
  std::mutex mu;
  std::unique_ptr<fleet::Board> board;
  std::map<std::string, json> plans;
  std::map<std::string, std::string> markets;  // robot -> address, once serving
  size_t traders = 0;                          // robots that serve (all or none)
  std::map<std::pair<std::string, std::string>, json> reports;  // (robot, "state k") -> report
  std::map<std::string, json> finals;
  std::string failure;
};

Result<net::Reply> board_reply(const json& j) {
  net::Reply r;
  r.body = j.dump();
  return r;
}

// The runs of a coordinator, one at a time: the board's handlers answer for the current one.
struct Runs {
  std::mutex mu;
  std::shared_ptr<RunBoard> current = std::make_shared<RunBoard>();
  std::shared_ptr<RunBoard> get() {
    std::lock_guard lock(mu);
    return current;
  }
};

void install_board(net::Server& server, const std::shared_ptr<Runs>& runs) {
  using RunHandler = std::function<Result<net::Reply>(RunBoard&, const json&)>;
  // A request of the current run goes to `f` with its board; one of another run (a robot left
  // over from it) is refused with the reason.
  auto on_run = [&server, runs](const char* path, size_t max_body, RunHandler f) {
    server.handle("POST", path, max_body, [runs, f = std::move(f)](const net::Request& r) -> Result<net::Reply> {
      XMAP_ASSIGN(json j, net::parse_json(r.body));
      std::shared_ptr<RunBoard> rb = runs->get();
      std::string run = j.value("run", "");
      if (run != rb->id)
        return board_reply(
            {{"error", fmt::format("the board is running '{}', not '{}' (a robot of another run?)", rb->id, run)}});
      return f(*rb, j);
    });
  };
  on_run(kPathJoin, 1 << 20, [](RunBoard& rb, const json& j) -> Result<net::Reply> {
    std::lock_guard lock(rb.mu);
    auto it = rb.plans.find(j.value("robot", ""));
    if (it == rb.plans.end()) return board_reply({{"error", "no such robot in this run"}});
    return board_reply({{"ready", true}, {"plan", it->second}});
  });
  on_run(kPathPeers, 1 << 20, [](RunBoard& rb, const json& j) -> Result<net::Reply> {
    std::lock_guard lock(rb.mu);
    rb.markets[j.value("robot", "")] = j.value("market", "");
    if (rb.markets.size() < rb.traders) return board_reply({{"ready", false}});
    json peers = json::object();
    for (const auto& [robot, address] : rb.markets) peers[robot] = address;
    return board_reply({{"ready", true}, {"peers", peers}});
  });
  auto state_handler = [](bool entering) {
    return [entering](RunBoard& rb, const json& j) -> Result<net::Reply> {
      if (!rb.board) return board_reply({{"error", "no run is under way"}});
      std::string robot = j.value("robot", ""), state = j.value("state", "");
      size_t k = j.value("semaphore", size_t(0));
      auto s = fleet::parse_state(state);
      if (!s) return board_reply({{"error", fmt::format("no state '{}'", state)}});
      fleet::Board::Answer a = entering ? rb.board->enter(robot, *s, k) : rb.board->exit(robot, *s, k);
      if (!a.error.empty()) return board_reply({{"error", a.error}});
      if (!entering && a.go && j.contains("report")) {
        std::lock_guard lock(rb.mu);
        rb.reports[{robot, fmt::format("{} {}", state, k)}] = j["report"];
      }
      return board_reply({{"go", a.go}});
    };
  };
  on_run(kPathEnter, 1 << 20, state_handler(true));
  on_run(kPathExit, 64 << 20, state_handler(false));
  on_run(kPathFinal, 1 << 20, [](RunBoard& rb, const json& j) -> Result<net::Reply> {
    if (j.contains("served")) {
      std::lock_guard lock(rb.mu);
      rb.finals[j.value("robot", "")] = j["served"];
      return board_reply({{"go", true}});
    }
    return board_reply({{"go", rb.board->finished()}});
  });
  on_run(kPathFail, 1 << 20, [](RunBoard& rb, const json& j) -> Result<net::Reply> {
    std::lock_guard lock(rb.mu);
    if (rb.failure.empty()) rb.failure = fmt::format("{}: {}", j.value("robot", "?"), j.value("error", "?"));
    return board_reply({{"go", true}});
  });
}

// The rows the coordinator writes, one per (robot, round).
struct Row {
  size_t trial = 0, round = 0;
  std::string arm, robot, street, log, condition;
  json mapping, trading, served;
  json pushing;  // CENTRAL: the trade of its publishing state (the push); else empty
};

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string o = "\"";
  for (char c : s) o += c == '"' ? std::string("\"\"") : std::string(1, c);
  return o + "\"";
}

std::string num(double v) { return fmt::format("{:.6g}", v); }

template <typename T>
T get_or(const json& j, const char* key, T fallback) {
  if (!j.is_object() || !j.contains(key) || j[key].is_null()) return fallback;
  return j[key].get<T>();
}

// The whole trade's bytes and CPU, summed over its states (xmap trade --json "states").
struct TradeSums {
  uint64_t sent = 0, received = 0;
  uint64_t market_sent = 0, market_received = 0;  // the market protocol's part (HTTP)
  uint64_t git_received = 0, objects = 0;         // git's: the wire bytes, the objects
  uint64_t git_pack = 0;                          // git's packs as stored (repeatable)
  std::map<std::string, double> cpu, seconds;
  size_t purchases = 0, nodes = 0, matched = 0, superseded = 0;
  size_t lhs = 0, rhs = 0, candidates = 0;  // Γ_M's node sets (ours, theirs) and pairs verified
  std::string partners;
};

void add_trade(TradeSums& s, const json& trading) {
  if (!trading.is_object() || !trading.contains("trade")) return;
  const json& t = trading["trade"];
  if (t.contains("states"))
    for (const auto& [name, c] : t["states"].items()) {
      s.sent += get_or<uint64_t>(c, "bytes_sent", 0);
      s.received += get_or<uint64_t>(c, "bytes_received", 0);
      if (name == "downloading") {
        s.git_received += get_or<uint64_t>(c, "bytes_received", 0);
        s.git_pack += get_or<uint64_t>(c, "pack_bytes", 0);
      } else {
        s.market_sent += get_or<uint64_t>(c, "bytes_sent", 0);
        s.market_received += get_or<uint64_t>(c, "bytes_received", 0);
      }
      s.cpu[name] += get_or<double>(c, "cpu_seconds", 0);
      s.seconds[name] += get_or<double>(c, "seconds", 0);
    }
  if (t.contains("purchases"))
    for (const json& p : t["purchases"]) {
      ++s.purchases;
      s.nodes += get_or<size_t>(p, "nodes", 0);
      s.objects += get_or<size_t>(p, "objects", 0);
      s.matched += get_or<size_t>(p, "matched", 0);
      s.lhs += get_or<size_t>(p, "compared_ours", 0);
      s.rhs += get_or<size_t>(p, "compared_theirs", 0);
      s.candidates += get_or<size_t>(p, "candidates", 0);
      s.superseded += get_or<size_t>(p, "superseded", 0);
    }
  if (t.contains("partners"))
    for (const json& p : t["partners"]) s.partners += (s.partners.empty() ? "" : " ") + p.get<std::string>();
  if (get_or<std::string>(t, "strategy", "") == "central") {  // one server, no purchases
    s.nodes += get_or<size_t>(t, "inserted", 0);
    s.objects += get_or<size_t>(t, "objects", 0);
    s.matched += get_or<size_t>(t, "matched", 0);
  }
}

// A drive's trading: its trade, and for CENTRAL the push before it.
TradeSums sums_of(const Row& r) {
  TradeSums s;
  add_trade(s, r.pushing);
  add_trade(s, r.trading);
  return s;
}

struct Output {
  std::ofstream drives, dropouts, timings, wire;
};

void write_headers(Output& o) {
  o.drives << "trial,arm,round,robot,street,log,condition,frames,localised,added,metres,dropouts,dropout_metres,"
              "longest_dropout,map_after_mapping,partners,purchases,nodes_bought,matched,superseded,lhs_nodes,rhs_nodes,"
              "candidates,market_bytes_sent,"
              "market_bytes_received,git_pack_bytes,git_objects,map_nodes,head\n";
  o.wire << "trial,arm,round,robot,bytes_sent,bytes_received,git_wire_bytes_received,served_bytes_sent,served_bytes_received\n";
  o.dropouts << "trial,arm,round,robot,street,metres\n";
  o.timings << "trial,arm,round,robot,mapping_cpu,mapping_seconds,trade_cpu,trade_seconds,sampling_cpu,tendering_cpu,"
               "advising_cpu,downloading_cpu,merging_cpu,purchasing_cpu,pushing_cpu,serving_cpu,downloading_seconds\n";
}

void write_row(Output& o, const Row& r) {
  const json& m = r.mapping;
  TradeSums t = sums_of(r);
  std::vector<double> drops = get_or<std::vector<double>>(m, "dropouts", {});
  double total = 0, longest = 0;
  size_t count = 0;
  for (double d : drops) {
    if (d <= 0) continue;
    ++count;
    total += d;
    longest = std::max(longest, d);
    o.dropouts << fmt::format("{},{},{},{},{},{}\n", r.trial, csv_field(r.arm), r.round, r.robot, r.street, num(d));
  }
  std::string head = get_or<std::string>(r.trading, "head", get_or<std::string>(m, "head", ""));
  size_t map_nodes = get_or<size_t>(r.trading, "map_nodes", get_or<size_t>(m, "map_nodes", 0));
  o.wire << fmt::format("{},{},{},{},{},{},{},{},{}\n", r.trial, csv_field(r.arm), r.round, r.robot, t.sent,
                        t.received, t.git_received, get_or<uint64_t>(r.served, "bytes_sent", 0),
                        get_or<uint64_t>(r.served, "bytes_received", 0));
  o.drives << fmt::format("{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                          r.trial,
                          csv_field(r.arm), r.round, r.robot, r.street, r.log, r.condition,
                          get_or<size_t>(m, "frames", 0), get_or<size_t>(m, "localised", 0),
                          get_or<size_t>(m, "added", 0), num(get_or<double>(m, "metres", 0)), count, num(total),
                          num(longest), get_or<size_t>(m, "map_nodes", 0), csv_field(t.partners), t.purchases, t.nodes,
                          t.matched, t.superseded, t.lhs, t.rhs, t.candidates, t.market_sent, t.market_received, t.git_pack,
                          t.objects, map_nodes, head);
  auto cpu = [&](const char* s) { return num(t.cpu.count(s) ? t.cpu[s] : 0); };
  auto both = [&](const char* key) { return get_or<double>(r.trading, key, 0) + get_or<double>(r.pushing, key, 0); };
  o.timings << fmt::format("{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n", r.trial, csv_field(r.arm), r.round,
                           r.robot, num(get_or<double>(m, "cpu_seconds", 0)), num(get_or<double>(m, "seconds", 0)),
                           num(both("cpu_seconds")), num(both("seconds")), cpu("sampling"), cpu("tendering"),
                           cpu("advising"), cpu("downloading"), cpu("merging"), cpu("purchasing"), cpu("pushing"), num(get_or<double>(r.served, "cpu_seconds", 0)),
                           num(t.seconds.count("downloading") ? t.seconds["downloading"] : 0));
}

// Robots on hosts of their own: one network namespace each, joined to the coordinator by a
// veth pair on one bridge (10.213.0.1/16; robot i at 10.213.0.(i+2)). Each namespace is held
// by a `sleep infinity` started in it (unshare), and robots and `ip` enter it with setns: no
// named namespaces, so nothing is mounted (`ip netns` bind-mounts /run/netns, which stayed
// behind in a fresh-machine root). Needs root (run_fleet checks it before anything is
// written). Torn down when destroyed, so a failed run leaves nothing behind.
struct Namespaces {
  std::string ip_program, bridge, log;
  std::vector<pid_t> holders;
  std::map<std::string, std::string> address;  // robot -> its IPv4 address
  std::map<std::string, int> netns;            // robot -> an open /proc/HOLDER/ns/net
  static constexpr const char* kBridgeAddress = "10.213.0.1";

  Status ip(const std::vector<std::string>& args, int in_netns = -1) const {
    std::vector<std::string> argv = {ip_program};
    argv.insert(argv.end(), args.begin(), args.end());
    SpawnNetwork where;
    where.netns = in_netns;
    XMAP_ASSIGN(Finished f, run(argv, "", {}, log, where));
    if (f.code != 0) return Error(Code::io, "'ip {}' exited {}:{}", fmt::join(args, " "), f.code, tail_of(log));
    return Status::Ok();
  }
  // A process in a network namespace of its own; the namespace, open.
  Result<int> hold(const std::string& sleep_program) {
    SpawnNetwork fresh;
    fresh.new_netns = true;
    XMAP_ASSIGN(pid_t pid, spawn({sleep_program, "infinity"}, "", {}, log, fresh));
    holders.push_back(pid);
    std::error_code ec;
    const fs::path ours = fs::read_symlink("/proc/self/ns/net", ec);
    const std::string theirs = fmt::format("/proc/{}/ns/net", pid);
    for (int i = 0; i < 200; ++i) {  // until the child has unshared (or exited)
      fs::path ns = fs::read_symlink(theirs, ec);
      if (!ec && ns != ours) {
        int fd = ::open(theirs.c_str(), O_RDONLY | O_CLOEXEC);
        if (fd < 0) break;
        return fd;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return Error(Code::io, "no network namespace of its own for a robot (unshare failed?):{}", tail_of(log));
  }
  Status make(const std::vector<std::string>& robots, const fs::path& log_file) {
    if (robots.size() > 250) return Error(Code::invalid, "netns: true takes at most 250 robots");
    XMAP_ASSIGN(ip_program, find_program("ip"));
    XMAP_ASSIGN(std::string sleep_program, find_program("sleep"));
    log = log_file.string();
    const std::string tag = std::to_string(::getpid() % 100000);
    bridge = "xmb" + tag;
    XMAP_TRY(ip({"link", "add", bridge, "type", "bridge"}));
    XMAP_TRY(ip({"addr", "add", std::string(kBridgeAddress) + "/16", "dev", bridge}));
    XMAP_TRY(ip({"link", "set", bridge, "up"}));
    for (size_t i = 0; i < robots.size(); ++i) {
      const std::string host_end = fmt::format("xh{}-{}", tag, i), robot_end = fmt::format("xr{}-{}", tag, i),
                        addr = fmt::format("10.213.0.{}", i + 2);
      XMAP_ASSIGN(int fd, hold(sleep_program));
      netns[robots[i]] = fd;
      XMAP_TRY(ip({"link", "add", host_end, "type", "veth", "peer", "name", robot_end}));
      XMAP_TRY(ip({"link", "set", robot_end, "netns", std::to_string(holders.back())}));
      XMAP_TRY(ip({"link", "set", host_end, "master", bridge}));
      XMAP_TRY(ip({"link", "set", host_end, "up"}));
      XMAP_TRY(ip({"addr", "add", addr + "/16", "dev", robot_end}, fd));
      XMAP_TRY(ip({"link", "set", robot_end, "up"}, fd));
      XMAP_TRY(ip({"link", "set", "lo", "up"}, fd));
      address[robots[i]] = addr;
    }
    return Status::Ok();
  }
  ~Namespaces() {
    // A namespace goes with its last process, and its veth pair with it.
    for (pid_t h : holders) {
      ::kill(h, SIGTERM);
      wait_for(h);
    }
    for (const auto& [robot, fd] : netns) ::close(fd);
    if (!bridge.empty()) (void)ip({"link", "del", bridge});
  }
};

struct Coordinator {
  Coordinator(Context& c, fleet::Config cf, fleet::Plan p) : ctx(c), config(std::move(cf)), plan(std::move(p)) {}
  Context& ctx;
  fleet::Config config;
  fleet::Plan plan;
  fs::path out, cache_dir;
  unsigned jobs = 1;
  std::string board_host = "127.0.0.1";
  std::unique_ptr<Namespaces> namespaces;  // netns: true
  std::unique_ptr<net::Server> server;
  std::shared_ptr<Runs> runs = std::make_shared<Runs>();
  std::string central_csv;  // CENTRAL's server, one line per run
};

Status init_repo(const fs::path& dir, const std::string& agent, const fleet::Config& c, const std::string& log) {
  std::string xmap = (executable_dir() / "xmap").string();
  std::vector<std::string> env = {"GIT_COMMITTER_DATE=" + date_env(kEpoch - 3600), "GIT_AUTHOR_DATE=" + date_env(kEpoch - 3600)};
  XMAP_ASSIGN(Finished f, run({xmap, "init", "--agent", agent, "--choice", c.choice, dir.string()}, "", env, log));
  if (f.code != 0) return Error(Code::io, "xmap init '{}' exited {}:{}", dir.string(), f.code, tail_of(log));
  return git({"-C", dir.string(), "config", "pack.threads", "1"}, log);
}

// A robot's shop: a bare clone its server serves, filled only when it publishes.
Status make_shop(const fs::path& work, const fs::path& shop, const std::string& log) {
  XMAP_TRY(git({"clone", "--quiet", "--bare", work.string(), shop.string()}, log));
  // Served packs must not depend on thread timing.
  return git({"-C", shop.string(), "config", "pack.threads", "1"}, log);
}

// CENTRAL's one server: a bare repository with xmap's pre-receive hook behind `git daemon
// --enable=receive-pack` (pushes are compare-and-swap on the branch, as git's always are),
// behind a delaying, counting proxy like every robot's server.
struct Central {
  pid_t daemon = 0;
  std::unique_ptr<net::TcpProxy> proxy;
  std::string url;
  json counters() const {
    return {{"cpu_seconds", daemon > 0 ? proc_cpu(daemon, true) : 0.0},
            {"bytes_sent", proxy ? proxy->bytes_down() : 0},
            {"bytes_received", proxy ? proxy->bytes_up() : 0},
            {"connections", proxy ? proxy->connections() : 0}};
  }
  ~Central() { stop(); }
  void stop() {
    if (daemon > 0) {
      ::kill(daemon, SIGTERM);
      wait_for(daemon);
      daemon = 0;
    }
    if (proxy) proxy->stop();
  }
};

Status start_central(Central& s, const fs::path& dir, const fleet::Config& c, unsigned latency_ms,
                     const std::string& host, const std::string& log) {
  fs::path repo = dir / "central.xmap";
  XMAP_TRY(init_repo(repo, "central", c, log));
  XMAP_ASSIGN(Finished h, run({(executable_dir() / "xmap").string(), "-C", repo.string(), "hooks", "install"}, "", {}, log));
  if (h.code != 0) return Error(Code::io, "xmap hooks install exited {}:{}", h.code, tail_of(log));
  XMAP_ASSIGN(uint16_t port, free_port(host));
  // git-daemon itself, not the `git daemon` wrapper, which would outlive a SIGTERM (and whose
  // CPU would not be the server's); it runs upload-pack and receive-pack from PATH.
  XMAP_ASSIGN(std::string exec_path, git_exec_path());
  const char* path = std::getenv("PATH");
  XMAP_ASSIGN(s.daemon, spawn({exec_path + "/git-daemon", "--reuseaddr", "--export-all", "--enable=receive-pack",
                               "--informative-errors", "--listen=" + host, "--port=" + std::to_string(port),
                               "--base-path=" + dir.string(), dir.string()},
                              "", {"PATH=" + exec_path + ":" + (path ? path : "/usr/bin:/bin")},
                              (dir / "central.daemon.log").string()));
  for (int i = 0; i < 400 && !accepts(host, port); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(25));
  if (!accepts(host, port)) return Error(Code::io, "git daemon for CENTRAL did not listen:{}", tail_of((dir / "central.daemon.log").string()));
  XMAP_ASSIGN(s.proxy, net::TcpProxy::start(port, std::chrono::milliseconds(latency_ms), host));
  s.url = fmt::format("git://{}:{}/central.xmap", host, s.proxy->port());
  return Status::Ok();
}

// The launch command's words for `robot`, its placeholders filled in.
std::vector<std::string> launch_words(const fleet::HostsConfig& h, const std::string& robot) {
  std::vector<std::string> words;
  for (std::string w : h.launch) {
    for (auto [key, value] : {std::pair<std::string, std::string>{"{robot}", robot}, {"{address}", h.address.at(robot)}})
      for (size_t at = w.find(key); at != std::string::npos; at = w.find(key, at + value.size()))
        w.replace(at, key.size(), value);
    words.push_back(std::move(w));
  }
  return words;
}

const fleet::LogSpec& spec_of(const fleet::Plan& plan, const std::string& id) {
  for (const fleet::LogSpec& l : plan.logs)
    if (l.id == id) return l;
  throw std::logic_error("a drive of a log the plan does not have: " + id);  // make_plan's invariant
}

// One trial of one arm: fresh repositories, one robot process each, until the board is done.
Result<std::vector<Row>> run_arm(Coordinator& co, size_t trial, const fleet::Arm& arm) {
  const fleet::Config& c = co.config;
  fs::path dir = co.out / "runs" / fmt::format("trial-{}", trial) / arm.name;
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir, ec);
  if (ec) return Error(Code::io, "unable to make '{}': {}", dir.string(), ec.message());
  auto rb = std::make_shared<RunBoard>();
  rb->id = fmt::format("trial-{}/{}", trial, arm.name);
  rb->board = std::make_unique<fleet::Board>(c.robots, c.rounds, co.jobs);
  const bool central = arm.strategy == "central";
  rb->traders = arm.trades() && !central ? c.robots.size() : 0;
  std::string log = (dir / "setup.log").string();
  Central server;
  if (central) {
    XMAP_TRY(start_central(server, dir, c, c.latency_ms, co.board_host, log));
    rb->board->serialise(fleet::State::publishing);
  }
  for (size_t i = 0; i < c.robots.size(); ++i) {
    const std::string& name = c.robots[i];
    fs::path repo = fs::absolute(dir / (name + ".xmap"));
    fs::path shop = fs::absolute(dir / (name + ".shop.git"));
    XMAP_TRY(init_repo(repo, name, c, log));
    if (arm.trades() && !central) XMAP_TRY(make_shop(repo, shop, log));
    if (central) XMAP_TRY(git({"-C", repo.string(), "remote", "add", "central", server.url}, log));
    json rounds = json::array();
    for (size_t k = 0; k < c.rounds; ++k) {
      const fleet::Drive& d = co.plan.trials[trial][k][i];
      rounds.push_back({{"log", d.log},
                        {"street", d.street},
                        {"condition", d.condition},
                        {"cache", fs::absolute(co.cache_dir / fleet::log_file_name(spec_of(co.plan, d.log))).string()},
                        {"time", kEpoch + int64_t(k) * 3600}});
    }
    json p = {{"robot", name},
              {"trial", trial},
              {"arm", arm.name},
              {"strategy", arm.strategy},
              {"central", central ? "central" : ""},  // the remote
              {"repo", repo.string()},
              {"shop", shop.string()},
              {"logs", fs::absolute(dir).string()},
              {"listen", co.namespaces       ? co.namespaces->address.at(name)
                         : c.hosts.enabled() ? c.hosts.address.at(name)
                                             : std::string("127.0.0.1")},
              {"latency_ms", c.latency_ms},
              {"seed", (Rng(c.seed).fork(trial).fork(seed_from(name)).next() >> 24)},
              {"rounds", rounds},
              {"trade",
               {{"shopping", c.shopping},
                {"window", c.window},
                {"budget", c.budget},
                {"max_features", c.max_features},
                {"epsilon", c.epsilon},
                {"exploit", c.exploit}}}};
    rb->plans[name] = p;
  }
  {
    std::lock_guard lock(co.runs->mu);
    co.runs->current = rb;
  }
  std::string board = fmt::format("{}:{}", co.board_host, co.server->port());
  std::map<std::string, pid_t> pids;
  Status failure;
  for (const std::string& name : c.robots) {
    std::vector<std::string> argv;
    if (c.hosts.enabled()) argv = launch_words(c.hosts, name);  // e.g. ssh -n HOST
    argv.insert(argv.end(), {c.hosts.program.empty() ? (executable_dir() / "xmap-vision").string() : c.hosts.program,
                             "fleet", "robot", "--board", board, "--name", name, "--run", rb->id});
    SpawnNetwork where;  // with netns: true, the robot's own namespace
    if (co.namespaces) where.netns = co.namespaces->netns.at(name);
    auto pid = spawn(argv, "", {}, (dir / (name + ".log")).string(), where);
    if (!pid.ok()) {
      failure = pid.status();
      break;
    }
    pids[name] = *pid;
  }
  // Wait for every robot; the first failure stops the others. On a terminal, a line tells the
  // forays driven and the trades made so far.
  auto t0 = std::chrono::steady_clock::now();
  const bool tty = co.ctx.err == &std::cerr && ::isatty(2);
  std::string shown;
  while (failure.ok() && !pids.empty()) {
    if (tty) {
      const size_t drives = c.robots.size() * c.rounds;
      std::string line = fmt::format("fleet: trial {}/{} {}: {}/{} forays", trial + 1, c.trials, arm.name,
                                     rb->board->exited(fleet::State::mapping), drives);
      if (arm.trades()) line += fmt::format(", {}/{} trades", rb->board->exited(fleet::State::trading), drives);
      if (line != shown) std::cerr << "\r" << line << std::flush;
      shown = line;
    }
    for (auto it = pids.begin(); it != pids.end();) {
      int status = 0;
      pid_t w = ::waitpid(it->second, &status, WNOHANG);
      if (w == it->second) {
        int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        if (code != 0 && failure.ok()) {
          std::lock_guard lock(rb->mu);
          failure = Error(Code::io, "trial {}, arm {}: {} exited {}{}:{}", trial, arm.name, it->first, code,
                          rb->failure.empty() ? "" : " (" + rb->failure + ")",
                          tail_of((dir / (it->first + ".log")).string()));
        }
        it = pids.erase(it);
      } else {
        ++it;
      }
    }
    {
      std::lock_guard lock(rb->mu);
      if (!rb->failure.empty() && failure.ok())
        failure = Error(Code::io, "trial {}, arm {}: {}", trial, arm.name, rb->failure);
    }
    if (std::chrono::steady_clock::now() - t0 > std::chrono::hours(6))
      failure = Error(Code::io, "trial {}, arm {}: the robots ran for 6 hours", trial, arm.name);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (!shown.empty()) std::cerr << "\r" << std::string(shown.size(), ' ') << "\r" << std::flush;
  for (const auto& [name, pid] : pids) {
    ::kill(pid, SIGTERM);
    wait_for(pid);
  }
  if (!failure.ok()) return failure;
  if (central) {
    json sc = server.counters();
    server.stop();
    co.central_csv += fmt::format("{},{},{},{},{},{},{},{}\n", trial, csv_field(arm.name), c.robots.size(), c.rounds,
                                  num(sc["cpu_seconds"].get<double>()), sc["bytes_sent"].get<uint64_t>(),
                                  sc["bytes_received"].get<uint64_t>(), sc["connections"].get<uint64_t>());
  }
  if (rb->board->most_busy() > co.jobs)
    return Error(Code::io, "the board let {} robots work at once with --jobs {}", rb->board->most_busy(), co.jobs);
  std::vector<Row> rows;
  std::lock_guard lock(rb->mu);
  for (size_t k = 0; k < c.rounds; ++k)
    for (size_t i = 0; i < c.robots.size(); ++i) {
      const fleet::Drive& d = co.plan.trials[trial][k][i];
      Row r;
      r.trial = trial, r.round = k, r.arm = arm.name, r.robot = d.robot;
      r.street = d.street, r.log = d.log, r.condition = d.condition;
      r.mapping = rb->reports[{d.robot, fmt::format("mapping {}", k)}];
      r.trading = rb->reports[{d.robot, fmt::format("trading {}", k)}];
      if (arm.strategy == "central") r.pushing = rb->reports[{d.robot, fmt::format("publishing {}", k)}];
      // What a robot served in round k is told when it enters mapping k + 1 (or at the end).
      r.served = k + 1 < c.rounds ? get_or<json>(rb->reports[{d.robot, fmt::format("mapping {}", k + 1)}],
                                                 "served_before", json::object())
                                  : rb->finals[d.robot];
      rows.push_back(std::move(r));
    }
  if (central) {  // no lost update: every robot ends where the server's branch is
    XMAP_ASSIGN(Repository cr, Repository::open((dir / "central.xmap").string()));
    XMAP_ASSIGN(Oid head, cr.head());
    for (const Row& r : rows)
      if (r.round + 1 == c.rounds && get_or<std::string>(r.trading, "head", "") != head.hex())
        return Error(Code::io, "trial {}, arm {}: {} ended at {}, the CENTRAL server at {}", trial, arm.name, r.robot,
                     get_or<std::string>(r.trading, "head", "?"), head.hex());
  }
  return rows;
}

// P(X >= x) of drop-outs: the survival function at each distinct length.
void survival(std::vector<double> xs, std::vector<double>& x, std::vector<double>& p) {
  std::sort(xs.begin(), xs.end());
  x.clear(), p.clear();
  const double n = double(xs.size());
  for (size_t i = 0; i < xs.size(); ++i) {
    if (i > 0 && xs[i] == xs[i - 1]) continue;
    x.push_back(xs[i]);
    p.push_back(double(xs.size() - i) / n);
  }
}

// Per (street, arm): drop-outs and distances, the figures the report and claims use.
struct StreetArm {
  std::vector<double> drops;
  double metres = 0, blind = 0;
  size_t frames = 0, localised = 0;
};

Status write_report(Coordinator& co, const std::vector<Row>& rows) {
  const fleet::Config& c = co.config;
  std::map<std::string, std::map<std::string, StreetArm>> by;  // street -> arm -> figures
  std::map<std::string, std::map<size_t, std::pair<double, size_t>>> map_size;  // arm -> round -> (sum, n)
  std::map<std::string, std::pair<double, double>> bytes;                      // arm -> (received, sent) per drive
  std::map<std::string, size_t> drives;
  for (const Row& r : rows) {
    StreetArm& s = by[r.street][r.arm];
    for (double d : get_or<std::vector<double>>(r.mapping, "dropouts", {}))
      if (d > 0) s.drops.push_back(d), s.blind += d;
    s.metres += get_or<double>(r.mapping, "metres", 0);
    s.frames += get_or<size_t>(r.mapping, "frames", 0);
    s.localised += get_or<size_t>(r.mapping, "localised", 0);
    auto& m = map_size[r.arm][r.round];
    m.first += double(get_or<size_t>(r.trading, "map_nodes", get_or<size_t>(r.mapping, "map_nodes", 0)));
    m.second += 1;
    TradeSums t = sums_of(r);
    bytes[r.arm].first += double(t.received);
    bytes[r.arm].second += double(t.sent);
    ++drives[r.arm];
  }
  fs::path plots = co.out / "plots";
  std::error_code ec;
  fs::create_directories(plots, ec);
  auto gp = find_gnuplot(co.ctx);
  std::ofstream md(co.out / "report.md");
  md << "# Fleet '" << c.name << "'\n\n";
  md << fmt::format("{} robots ({}), {} rounds, {} trials, seed {}; streets {}; arms {}; latency {} ms; "
                    "logs of at most {} frames {} m apart.\n\n",
                    c.robots.size(), fmt::join(c.robots, ", "), c.rounds, c.trials, c.seed, fmt::join(c.streets, ", "),
                    [&] {
                      std::vector<std::string> n;
                      for (const auto& a : c.arms) n.push_back(a.name);
                      return fmt::format("{}", fmt::join(n, ", "));
                    }(),
                    c.latency_ms, c.frames ? std::to_string(c.frames) : std::string("all"), c.spacing);
  md << "## Localisation by street\n\nBlind: metres driven on odometry alone (drop-outs) per 100 m driven.\n\n";
  md << "| street | arm | frames | localised | drop-outs | blind per 100 m | longest (m) |\n|---|---|---|---|---|---|---|\n";
  for (const auto& [street, arms] : by) {
    Plot p;
    p.title = fmt::format("{}: P(X >= x) of drop-outs", street);
    p.x.label = "drop-out x (m)";
    p.y.label = "P(X >= x)";
    p.y.min = 0, p.y.max = 1;
    p.key = "top right";
    for (const auto& [arm, s] : arms) {
      double longest = s.drops.empty() ? 0 : *std::max_element(s.drops.begin(), s.drops.end());
      md << fmt::format("| {} | {} | {} | {:.1f}% | {} | {:.2f} | {:.1f} |\n", street, arm, s.frames,
                        s.frames ? 100.0 * double(s.localised) / double(s.frames) : 0.0, s.drops.size(),
                        s.metres > 0 ? 100 * s.blind / s.metres : 0.0, longest);
      PlotSeries ser;
      ser.title = arm;
      ser.kind = PlotKind::steps;
      survival(s.drops, ser.x, ser.y);
      if (!ser.x.empty()) p.series.push_back(std::move(ser));
    }
    if (gp.ok() && !p.series.empty()) {
      std::string file = (plots / fmt::format("dropouts-{}.png", street)).string();
      XMAP_TRY(render_png(*gp, p, file));
    }
  }
  md << "\n";
  for (const auto& [street, arms] : by)
    md << fmt::format("![{}](plots/dropouts-{}.png)\n", street, street);
  {
    Plot p;
    p.title = "map size after each round (mean over robots and trials)";
    p.x.label = "round";
    p.y.label = "live nodes";
    for (const auto& [arm, rounds] : map_size) {
      PlotSeries s;
      s.title = arm;
      s.kind = PlotKind::linespoints;
      for (const auto& [k, v] : rounds) s.x.push_back(double(k)), s.y.push_back(v.first / double(v.second));
      p.series.push_back(std::move(s));
    }
    if (gp.ok()) XMAP_TRY(render_png(*gp, p, (plots / "map-size.png").string()));
    md << "\n## Resources\n\n![map size](plots/map-size.png)\n\n| arm | bytes received per trade | bytes sent per trade |\n|---|---|---|\n";
    for (const auto& [arm, b] : bytes)
      md << fmt::format("| {} | {:.0f} | {:.0f} |\n", arm, b.first / double(drives[arm]), b.second / double(drives[arm]));
  }
  md << "\nFiles: drives.csv (one line per robot and round), dropouts.csv (one line per drop-out): the same bytes "
        "for the same seed, whatever --jobs and latency; their git bytes are those of the packs received. "
        "timings.csv (CPU and wall time) and wire.csv (all bytes on the wire, progress messages included) are "
        "not: git sends progress on a timer, so its messages vary by some hundred bytes.\n";
  if (!gp.ok()) md << "\n(No plots: " << gp.status().message() << ".)\n";
  // The summary the case-study scripts read: one line per street and arm.
  std::ofstream sum(co.out / "summary.csv");
  sum << "street,arm,frames,localised,dropouts,blind_per_100m,longest,p_ge_10m\n";
  for (const auto& [street, arms] : by)
    for (const auto& [arm, s] : arms) {
      double longest = s.drops.empty() ? 0 : *std::max_element(s.drops.begin(), s.drops.end());
      size_t ge10 = size_t(std::count_if(s.drops.begin(), s.drops.end(), [](double d) { return d >= 10; }));
      sum << fmt::format("{},{},{},{},{},{},{},{}\n", street, csv_field(arm), s.frames, s.localised, s.drops.size(),
                         num(s.metres > 0 ? 100 * s.blind / s.metres : 0), num(longest),
                         num(s.drops.empty() ? 0 : double(ge10) / double(s.drops.size())));
    }
  if (!sum || !md) return Error(Code::io, "unable to write the report under '{}'", co.out.string());
  return Status::Ok();
}

int run_fleet(Context& ctx, const FleetArgs& a) {
  ::signal(SIGPIPE, SIG_IGN);
  XMAP_ASSIGN_OR_REPORT(std::string text, read_file(a.file, size_t{1} << 20));
  XMAP_ASSIGN_OR_REPORT(fleet::Config config, fleet::parse_config(text, a.file));
  if (a.seed) config.seed = *a.seed;
  if (a.trials) {
    if (*a.trials == 0) return report(ctx, Error(Code::invalid, "--trials must be at least 1"));
    config.trials = *a.trials;
  }
  if (a.latency) {
    if (*a.latency > 10000) return report(ctx, Error(Code::invalid, "--latency is at most 10000 ms"));
    config.latency_ms = *a.latency;
  }
  if (config.netns && ::geteuid() != 0)
    return report(ctx, Error(Code::invalid, "{}: netns: true needs root (network namespaces, veth pairs, a bridge)", a.file));
  if (config.hosts.enabled() && config.hosts.launch[0].find('/') == std::string::npos) {
    // spawn runs a path; the launch command is found on PATH once, before anything is written.
    auto found = find_program(config.hosts.launch[0]);
    if (!found.ok()) return report(ctx, Error(Code::invalid, "{}: hosts.launch: {}", a.file, found.status().message()));
    config.hosts.launch[0] = *found;
  }
  net::Limits limits;
  limits.threads = std::max<size_t>(8, config.robots.size() + 2);
  limits.max_request_bytes = 64 << 20;
  std::unique_ptr<net::Server> board;  // on hosts, the board's address is checked before anything is written
  if (config.hosts.enabled()) {
    auto s = net::Server::listen(config.hosts.board, 0, limits, {});
    if (!s.ok())
      return report(ctx, Error(Code::invalid, "{}: hosts.board: the board cannot listen on {} ({}): is it an address of this machine?",
                               a.file, config.hosts.board, s.status().message()));
    board = std::move(s).value();
  }
  std::error_code ec;
  if (a.out.empty()) return report(ctx, Error(Code::invalid, "--out DIR is required"));
  if (fs::exists(a.out, ec) && !fs::is_empty(a.out, ec) && !a.force)
    return report(ctx, Error(Code::invalid, "'{}' exists and is not empty (use --force to overwrite it)", a.out));
  // The world, and the streets and conditions checked against it before anything is written.
  Result<world::World> w = config.world_dir.empty() ? world::World::make([&] {
    world::MakeOptions o;
    o.seed = config.world_seed;
    return o;
  }())
                                                    : world::World::load(config.world_dir);
  if (!w.ok()) return report(ctx, w.status());
  for (const std::string& s : config.streets)
    if (!w->find_street(s)) {
      std::vector<std::string> known;
      for (const auto& st : w->streets()) known.push_back(st.name);
      return report(ctx, Error(Code::invalid, "{}: the world has no street '{}' (it has {})", a.file, s, fmt::join(known, ", ")));
    }
  for (const std::string& cond : config.conditions)
    if (auto f = world::find_condition(cond); !f.ok()) return report(ctx, f.status().with_context(a.file + ": "));
  if (!config.change_robot.empty())
    if (auto f = world::find_condition(config.change_condition); !f.ok())
      return report(ctx, f.status().with_context(a.file + ": "));
  XMAP_ASSIGN_OR_REPORT(fleet::Plan plan, fleet::make_plan(config));

  Coordinator co{ctx, config, plan};
  co.out = fs::absolute(a.out);
  co.jobs = a.jobs ? a.jobs : std::max(1u, std::thread::hardware_concurrency());
  fs::create_directories(co.out, ec);
  if (ec) return report(ctx, Error(Code::io, "unable to make '{}': {}", a.out, ec.message()));
  fs::remove_all(co.out / "runs", ec);
  // A template repository gives the fleet's format: the features and vocabulary the cache uses.
  const fs::path template_repo = co.out / "runs" / "template.xmap";
  fs::create_directories(co.out / "runs", ec);
  if (Status s = init_repo(template_repo, "fleet", config, (co.out / "runs" / "setup.log").string()); !s.ok())
    return report(ctx, s);
  XMAP_ASSIGN_OR_REPORT(Repository tmpl, Repository::open(template_repo.string()));
  XMAP_ASSIGN_OR_REPORT(Oid root, tmpl.head());
  XMAP_ASSIGN_OR_REPORT(CommitInfo root_info, tmpl.read_commit(root));
  XMAP_ASSIGN_OR_REPORT(auto loc, repo_localiser(tmpl, root_info.tree));
  const Format& format = tmpl.format();
  std::string key = fleet::cache_key(config, format.features, format.vocabulary ? format.vocabulary->hex() : "");
  co.cache_dir = a.cache.empty() ? co.out / "cache" / key : fs::path(a.cache) / key;
  fs::create_directories(co.cache_dir, ec);
  if (ec) return report(ctx, Error(Code::io, "unable to make '{}': {}", co.cache_dir.string(), ec.message()));
  {
    size_t made = 0, i = 0;
    Progress progress(ctx, "logs", plan.logs.size());
    auto c0 = std::chrono::steady_clock::now();
    for (const fleet::LogSpec& l : plan.logs) {
      fs::path file = co.cache_dir / fleet::log_file_name(l);
      if (!fs::exists(file, ec)) {
        XMAP_ASSIGN_OR_REPORT(fleet::CachedLog log, fleet::make_log(*w, *loc, config, l, co.jobs));
        if (Status s = fleet::write_log(log, file); !s.ok()) return report(ctx, s);
        ++made;
      }
      progress.tick(++i);
    }
    *ctx.err << fmt::format("fleet: {} logs ({} made now, in {:.1f} s) under {}\n", plan.logs.size(), made,
                            std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count(),
                            co.cache_dir.string());
  }
  if (config.netns) {
    co.namespaces = std::make_unique<Namespaces>();
    if (Status s = co.namespaces->make(config.robots, co.out / "runs" / "netns.log"); !s.ok()) return report(ctx, s);
    co.board_host = Namespaces::kBridgeAddress;
  }
  if (board) {
    co.board_host = config.hosts.board;
    co.server = std::move(board);
  } else {
    XMAP_ASSIGN_OR_REPORT(co.server, net::Server::listen(co.board_host, 0, limits, {}));
  }
  install_board(*co.server, co.runs);
  if (Status s = co.server->start(); !s.ok()) return report(ctx, s);
  Output o;
  o.drives.open(co.out / "drives.csv");
  o.dropouts.open(co.out / "dropouts.csv");
  o.timings.open(co.out / "timings.csv");
  o.wire.open(co.out / "wire.csv");
  write_headers(o);
  std::vector<Row> all;
  for (size_t t = 0; t < config.trials; ++t)
    for (const fleet::Arm& arm : config.arms) {
      auto w0 = std::chrono::steady_clock::now();
      XMAP_ASSIGN_OR_REPORT(std::vector<Row> rows, run_arm(co, t, arm));
      for (const Row& r : rows) write_row(o, r);
      o.drives.flush();
      size_t frames = 0, localised = 0;
      for (const Row& r : rows) {
        frames += get_or<size_t>(r.mapping, "frames", 0);
        localised += get_or<size_t>(r.mapping, "localised", 0);
      }
      *ctx.err << fmt::format("fleet: trial {}/{} {}: {} drives, {:.1f}% of frames localised, {:.1f} s\n", t + 1,
                              config.trials, arm.name, rows.size(), frames ? 100.0 * double(localised) / double(frames) : 0.0,
                              std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count());
      all.insert(all.end(), std::make_move_iterator(rows.begin()), std::make_move_iterator(rows.end()));
    }
  o.drives.close(), o.dropouts.close(), o.timings.close(), o.wire.close();
  if (!co.central_csv.empty()) {
    std::ofstream cs(co.out / "central.csv");
    cs << "trial,arm,robots,rounds,server_cpu,bytes_sent,bytes_received,connections\n" << co.central_csv;
    if (!cs) return report(ctx, Error(Code::io, "unable to write under '{}'", a.out));
  }
  if (!o.drives || !o.dropouts || !o.timings || !o.wire) return report(ctx, Error(Code::io, "unable to write under '{}'", a.out));
  if (Status s = write_report(co, all); !s.ok()) return report(ctx, s);
  *ctx.out << fmt::format("fleet '{}': {} drives written to {}\n", config.name, all.size(), a.out);
  return kExitOk;
}

}  // namespace

void setup_fleet(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand("fleet", "Run whole fleets of robots as repeatable state machines");
  cmd->require_subcommand(1);
  {
    auto a = std::make_shared<FleetArgs>();
    CLI::App* sub = cmd->add_subcommand("run", "Run the experiment FLEET.yaml describes, writing results to DIR");
    sub->add_option("FLEET", a->file, "The fleet's description (YAML; its keys: xmap-fleet(1))")->required();
    sub->add_option("--out", a->out, "Directory for results: CSV files, plots, report.md, runs/")->required();
    sub->add_option("--seed", a->seed, "Seed of the plan (default: the file's)");
    sub->add_option("--trials", a->trials, "Monte Carlo trials (default: the file's)");
    sub->add_option("--jobs", a->jobs, "Robots working at once, and threads making the cache (default: cores)");
    sub->add_option("--latency", a->latency, "One-way delay in front of each robot's server, ms (default: the file's)");
    sub->add_option("--cache", a->cache, "Keep the logs' features here, to reuse across runs (default: DIR/cache)");
    sub->add_flag("--force", a->force, "Write into DIR even when it holds an earlier run");
    sub->callback([a, &ctx] { ctx.exit_code = run_fleet(ctx, *a); });
  }
  {
    auto a = std::make_shared<FleetArgs>();
    CLI::App* sub = cmd->add_subcommand("robot", "One robot of a fleet, driven by the board of xmap fleet run");
    sub->add_option("--board", a->board, "The board's HOST:PORT")->required();
    sub->add_option("--name", a->name, "This robot's name")->required();
    sub->add_option("--run", a->run, "The run it belongs to (trial-T/ARM), as the coordinator says")->required();
    sub->callback([a, &ctx] { ctx.exit_code = run_robot(ctx, *a); });
  }
}

}  // namespace xmap::cli
