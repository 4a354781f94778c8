// The fleet library: FLEET.yaml (every field, and errors that name the file, the line and the
// key), the plan of logs and drives (determinism, no log driven twice in a trial, the three
// assignments, the mid-run change), the synchronisation board (entry points, the jobs limit,
// errors, a threaded run) and cached logs (a round trip through the file, corruption, and EBN
// driving a cached log exactly as it drives the rendered frames). The cache tests render a few
// frames of the real street world with the default vocabulary; a missing file fails them.
#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"
#include "xmap/fleet/board.h"
#include "xmap/fleet/cache.h"
#include "xmap/fleet/config.h"
#include "xmap/fleet/plan.h"
#include "xmap/model/codec.h"
#include "xmap/vision/ebn.h"
#include "xmap/vision/features.h"
#include "xmap/vision/localiser.h"
#include "xmap/vision/vocabulary.h"
#include "xmap/world/world.h"

namespace xmap::fleet {
namespace {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// Config

// True when `msg` says "line N" for exactly this N (not "line 12" for N = 1).
bool names_line(const std::string& msg, int n) {
  const std::string want = "line " + std::to_string(n);
  for (size_t at = msg.find(want); at != std::string::npos; at = msg.find(want, at + 1)) {
    size_t end = at + want.size();
    if (end == msg.size() || !std::isdigit(static_cast<unsigned char>(msg[end]))) return true;
  }
  return false;
}

// Parses `yaml` and expects Code::invalid naming the source, line `line` and `key` (when given).
void expect_invalid(const std::string& yaml, int line, const std::string& key) {
  SCOPED_TRACE(yaml);
  Result<Config> r = parse_config(yaml, "fleets/FLEET.yaml");
  ASSERT_FALSE(r.ok()) << "parsed";
  const std::string& msg = r.status().message();
  EXPECT_EQ(r.status().code(), Code::invalid) << msg;
  EXPECT_NE(msg.find("fleets/FLEET.yaml"), std::string::npos) << msg;
  EXPECT_TRUE(names_line(msg, line)) << "want line " << line << ": " << msg;
  if (!key.empty()) {
    EXPECT_NE(msg.find(key), std::string::npos) << "want key " << key << ": " << msg;
  }
}

TEST(FleetConfig, FullFileParsesIntoEveryField) {
  const std::string yaml =
      "name: trial-a\n"
      "world:\n"
      "  seed: 7\n"
      "streets: [ST-ANNES, BEVINGTON, BROAD]\n"
      "robots: 3\n"
      "rounds: 2\n"
      "logs:\n"
      "  per_street: 4\n"
      "  conditions: [day, night]\n"
      "  frames: 10\n"
      "  spacing: 1.5\n"
      "assignment: fixed\n"
      "choice: inliers\n"
      "shopping: whole\n"
      "window: 2\n"
      "budget: 20000\n"
      "max_features: 300\n"
      "epsilon: 0.25\n"
      "exploit: best-mean\n"
      "latency_ms: 20\n"
      "netns: true\n"
      "trials: 3\n"
      "seed: 42\n"
      "change:\n"
      "  robot: robot2\n"
      "  round: 1\n"
      "  condition: fog\n";
  Result<Config> r = parse_config(yaml, "FLEET.yaml");
  ASSERT_TRUE(r.ok()) << r.status().message();
  const Config& c = *r;
  EXPECT_EQ(c.name, "trial-a");
  EXPECT_EQ(c.world_seed, 7u);
  EXPECT_EQ(c.world_dir, "");
  EXPECT_EQ(c.streets, (std::vector<std::string>{"ST-ANNES", "BEVINGTON", "BROAD"}));
  EXPECT_EQ(c.robots, (std::vector<std::string>{"robot1", "robot2", "robot3"}));
  EXPECT_EQ(c.rounds, 2u);
  EXPECT_EQ(c.logs_per_street, 4u);
  EXPECT_EQ(c.conditions, (std::vector<std::string>{"day", "night"}));
  EXPECT_EQ(c.frames, 10u);
  EXPECT_DOUBLE_EQ(c.spacing, 1.5);
  EXPECT_EQ(c.assignment, Assignment::fixed);
  // Arms default to single-robot EBN against trading everything.
  ASSERT_EQ(c.arms.size(), 2u);
  EXPECT_EQ(c.arms[0].name, "ebn");
  EXPECT_EQ(c.arms[0].strategy, "");
  EXPECT_FALSE(c.arms[0].trades());
  EXPECT_EQ(c.arms[1].name, "all");
  EXPECT_EQ(c.arms[1].strategy, "all");
  EXPECT_TRUE(c.arms[1].trades());
  EXPECT_EQ(c.choice, "inliers");
  EXPECT_EQ(c.shopping, "");  // whole: the whole map
  EXPECT_EQ(c.window, 2u);
  EXPECT_EQ(c.budget, 20000u);
  EXPECT_EQ(c.max_features, 300u);
  EXPECT_DOUBLE_EQ(c.epsilon, 0.25);
  EXPECT_EQ(c.exploit, "best-mean");
  EXPECT_EQ(c.latency_ms, 20u);
  EXPECT_TRUE(c.netns);
  EXPECT_EQ(c.trials, 3u);
  EXPECT_EQ(c.seed, 42u);
  EXPECT_EQ(c.change_robot, "robot2");
  EXPECT_EQ(c.change_round, 1u);
  EXPECT_EQ(c.change_condition, "fog");
}

TEST(FleetConfig, RobotListArmsAndDefaults) {
  const std::string yaml =
      "world: {dir: /tmp/world}\n"
      "streets: [BROAD]\n"
      "robots: [alice, bob, carol.2]\n"
      "arms: [ebn, bandit-explore, 'central:b']\n"
      "shopping: recommend\n";
  Result<Config> r = parse_config(yaml, "FLEET.yaml");
  ASSERT_TRUE(r.ok()) << r.status().message();
  const Config& c = *r;
  EXPECT_EQ(c.world_dir, "/tmp/world");
  EXPECT_EQ(c.robots, (std::vector<std::string>{"alice", "bob", "carol.2"}));
  ASSERT_EQ(c.arms.size(), 3u);
  EXPECT_EQ(c.arms[0].name, "ebn");
  EXPECT_EQ(c.arms[0].strategy, "");
  EXPECT_EQ(c.arms[1].name, "bandit-explore");
  EXPECT_EQ(c.arms[1].strategy, "bandit-explore");
  EXPECT_EQ(c.arms[2].name, "central:b");
  EXPECT_EQ(c.arms[2].strategy, "central");
  EXPECT_EQ(c.shopping, "recommend");
  // Everything not written keeps its default.
  const Config d;
  EXPECT_EQ(c.name, d.name);
  EXPECT_EQ(c.world_seed, d.world_seed);
  EXPECT_EQ(c.rounds, d.rounds);
  EXPECT_EQ(c.conditions, d.conditions);
  EXPECT_EQ(c.frames, d.frames);
  EXPECT_EQ(c.assignment, Assignment::permute);
  EXPECT_EQ(c.trials, d.trials);
  EXPECT_EQ(c.change_robot, "");
}

TEST(FleetConfig, UnknownTopLevelKeyNamesLineAndKey) {
  expect_invalid(
      "streets: [BROAD, ST-ANNES]\n"
      "robots: 3\n"
      "round: 4\n",
      3, "round");
}

TEST(FleetConfig, KeyGivenTwice) {
  expect_invalid(
      "streets: [BROAD]\n"
      "robots: 2\n"
      "rounds: 2\n"
      "rounds: 3\n",
      4, "rounds");
  expect_invalid(
      "streets: [BROAD]\n"
      "robots: 2\n"
      "logs: {frames: 10, frames: 20}\n",
      3, "frames");
}

TEST(FleetConfig, UnknownKeyInLogs) {
  expect_invalid(
      "streets: [BROAD]\n"
      "robots: 2\n"
      "logs:\n"
      "  frames: 10\n"
      "  spacin: 2\n",
      5, "spacin");
}

TEST(FleetConfig, OneRobotIsNotAFleet) {
  expect_invalid(
      "streets: [BROAD]\n"
      "robots: 1\n",
      2, "robots");
}

TEST(FleetConfig, RobotNamedTwice) {
  Result<Config> r = parse_config("streets: [BROAD]\nrobots: [ann, bob, ann]\n", "fleets/FLEET.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("ann"), std::string::npos) << r.status().message();
  expect_invalid("streets: [BROAD]\nrobots: [ann, bob, ann]\n", 2, "robots");
}

TEST(FleetConfig, BadArmName) {
  expect_invalid(
      "streets: [BROAD]\n"
      "robots: 2\n"
      "arms: [ebn, bandit-explode]\n",
      3, "arms");
  Result<Config> r = parse_config("streets: [BROAD]\nrobots: 2\narms: [ebn, bandit-explode]\n", "x");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("bandit-explode"), std::string::npos) << r.status().message();
}

TEST(FleetConfig, EpsilonOutOfRange) {
  expect_invalid(
      "streets: [BROAD]\n"
      "robots: 2\n"
      "trials: 2\n"
      "epsilon: 1.5\n",
      4, "epsilon");
}

TEST(FleetConfig, NegativeRoundsDoNotWrap) {
  expect_invalid(
      "streets: [BROAD]\n"
      "robots: 2\n"
      "rounds: -1\n",
      3, "rounds");
}

TEST(FleetConfig, YamlSyntaxError) {
  expect_invalid(
      "streets: [BROAD]\n"
      "robots: 2\n"
      "rounds: 2: 3\n"
      "trials: 2\n",
      3, "");
  // A document that is not YAML at all still names the file.
  Result<Config> r = parse_config("streets: [BROAD\n", "fleets/FLEET.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Code::invalid);
  EXPECT_NE(r.status().message().find("fleets/FLEET.yaml"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("line "), std::string::npos) << r.status().message();
}

TEST(FleetConfig, DocumentThatIsNotAMapping) {
  expect_invalid("- streets\n- robots\n", 1, "");
  Result<Config> r = parse_config("- streets\n- robots\n", "fleets/FLEET.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("mapping"), std::string::npos) << r.status().message();
}

TEST(FleetConfig, ChangeRobotMustBeARobot) {
  expect_invalid(
      "streets: [BROAD]\n"
      "robots: 3\n"
      "change:\n"
      "  round: 2\n"
      "  robot: robot4\n",
      5, "change.robot");
}

TEST(FleetConfig, HostsGiveEveryRobotAnAddressAndALaunchCommand) {
  Result<Config> r = parse_config(
      "streets: [BROAD]\n"
      "robots: [ann, bob]\n"
      "hosts:\n"
      "  board: 10.0.0.1\n"
      "  launch: [ssh, -n, -o, BatchMode=yes, \"pi@{address}\", \"{robot}\"]\n"
      "  program: /opt/xmap/bin/xmap-vision\n"
      "  robots: {ann: 10.0.0.11, bob: 10.0.0.11}\n",
      "fleets/FLEET.yaml");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->hosts.enabled());
  EXPECT_EQ(r->hosts.board, "10.0.0.1");
  EXPECT_EQ(r->hosts.launch, (std::vector<std::string>{"ssh", "-n", "-o", "BatchMode=yes", "pi@{address}", "{robot}"}));
  EXPECT_EQ(r->hosts.program, "/opt/xmap/bin/xmap-vision");
  // Two robots may share a host.
  EXPECT_EQ(r->hosts.address, (std::map<std::string, std::string>{{"ann", "10.0.0.11"}, {"bob", "10.0.0.11"}}));
  Result<Config> none = parse_config("streets: [BROAD]\nrobots: 2\n", "x");
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->hosts.enabled());
}

TEST(FleetConfig, BadHostsAreRefusedNamingTheKey) {
  const std::string head = "streets: [BROAD]\nrobots: 2\nhosts:\n";
  const std::string board = "  board: 10.0.0.1\n", launch = "  launch: [ssh, \"{address}\"]\n";
  const std::string both = "  robots: {robot1: 10.0.0.2, robot2: 10.0.0.3}\n";
  expect_invalid(head + launch + both, 4, "board");  // the line of the map's first key
  expect_invalid(head + board + both, 4, "launch");
  expect_invalid(head + board + launch, 4, "hosts.robots");
  expect_invalid(head + "  board: coordinator.lab\n" + launch + both, 4, "hosts.board");
  expect_invalid(head + board + "  launch: ssh {address}\n" + both, 5, "hosts.launch");
  expect_invalid(head + board + "  launch: []\n" + both, 5, "hosts.launch");
  expect_invalid(head + board + "  launch: [ssh, \"{adress}\"]\n" + both, 5, "{adress}");
  expect_invalid(head + board + launch + "  program: bin/xmap-vision\n" + both, 6, "hosts.program");
  expect_invalid(head + board + launch + "  robots: {robot1: 10.0.0.2}\n", 6, "robot2");
  expect_invalid(head + board + launch + "  robots: {robot1: 10.0.0.2, robot2: 10.0.0.3, robot3: 10.0.0.4}\n", 6,
                 "robot3");
  expect_invalid(head + board + launch + "  robots: {robot1: 10.0.0.2, robot2: 10.0.0.300}\n", 6,
                 "hosts.robots.robot2");
  expect_invalid(head + board + launch + "  user: pi\n" + both, 6, "user");
  expect_invalid("streets: [BROAD]\nrobots: 2\nnetns: true\nhosts:\n" + board + launch + both, 5, "netns");
}

// ---------------------------------------------------------------------------------------------
// Plan

Config plan_config() {
  Config c;
  c.streets = {"ALPHA", "BETA", "GAMMA"};
  c.robots = {"r1", "r2", "r3", "r4"};
  c.rounds = 4;
  c.trials = 3;
  c.seed = 11;
  c.conditions = {"day", "dusk", "night", "fog"};
  return c;
}

Plan plan_of(const Config& c) {
  Result<Plan> p = make_plan(c);
  EXPECT_TRUE(p.ok()) << p.status().message();
  return p.ok() ? std::move(p).value() : Plan{};
}

using DriveKey = std::tuple<std::string, std::string, std::string, std::string>;
using LogKey = std::tuple<std::string, std::string, std::string, uint64_t>;

std::vector<std::vector<std::vector<DriveKey>>> schedule(const Plan& p) {
  std::vector<std::vector<std::vector<DriveKey>>> out;
  for (const auto& trial : p.trials) {
    out.emplace_back();
    for (const auto& round : trial) {
      out.back().emplace_back();
      for (const Drive& d : round) out.back().back().emplace_back(d.robot, d.log, d.street, d.condition);
    }
  }
  return out;
}

std::vector<LogKey> pool(const Plan& p) {
  std::vector<LogKey> out;
  for (const LogSpec& l : p.logs) out.emplace_back(l.id, l.street, l.condition, l.seed);
  return out;
}

// The shape every plan has, and the rules every plan keeps.
void check_plan(const Config& c, const Plan& p) {
  ASSERT_EQ(p.trials.size(), c.trials);
  EXPECT_TRUE(std::is_sorted(p.logs.begin(), p.logs.end(), [](const LogSpec& a, const LogSpec& b) { return a.id < b.id; }));
  for (size_t t = 0; t < p.trials.size(); ++t) {
    ASSERT_EQ(p.trials[t].size(), c.rounds);
    std::set<std::string> driven;
    for (size_t k = 0; k < c.rounds; ++k) {
      ASSERT_EQ(p.trials[t][k].size(), c.robots.size());
      for (size_t i = 0; i < c.robots.size(); ++i) {
        const Drive& d = p.trials[t][k][i];
        EXPECT_EQ(d.robot, c.robots[i]);
        EXPECT_TRUE(driven.insert(d.log).second) << "trial " << t << " drives " << d.log << " twice";
        const LogSpec* l = p.find(d.log);
        ASSERT_NE(l, nullptr) << d.log;
        EXPECT_EQ(l->street, d.street);
        EXPECT_EQ(l->condition, d.condition);
        EXPECT_NE(std::find(c.streets.begin(), c.streets.end(), d.street), c.streets.end()) << d.street;
        if (c.change_robot.empty()) {
          EXPECT_NE(std::find(c.conditions.begin(), c.conditions.end(), d.condition), c.conditions.end())
              << d.condition;
        }
      }
    }
  }
}

TEST(FleetPlan, DeterministicForOneSeed) {
  for (Assignment a : {Assignment::permute, Assignment::fixed, Assignment::random}) {
    SCOPED_TRACE(assignment_name(a));
    Config c = plan_config();
    c.assignment = a;
    Plan p1 = plan_of(c), p2 = plan_of(c);
    EXPECT_FALSE(p1.logs.empty());
    EXPECT_EQ(pool(p1), pool(p2));
    EXPECT_EQ(schedule(p1), schedule(p2));
  }
}

TEST(FleetPlan, AnotherSeedAnotherSchedule) {
  Config c = plan_config();
  Plan p1 = plan_of(c);
  c.seed = 12;
  Plan p2 = plan_of(c);
  EXPECT_NE(schedule(p1), schedule(p2));
  EXPECT_NE(pool(p1), pool(p2));  // at least the foray seeds move
}

TEST(FleetPlan, NoLogTwiceInATrialAndOnlyConfiguredStreetsAndConditions) {
  for (Assignment a : {Assignment::permute, Assignment::fixed, Assignment::random}) {
    for (uint64_t seed : {uint64_t(1), uint64_t(2), uint64_t(3)}) {
      SCOPED_TRACE(std::string(assignment_name(a)) + " seed " + std::to_string(seed));
      Config c = plan_config();
      c.assignment = a;
      c.seed = seed;
      c.rounds = 6;
      Plan p = plan_of(c);
      check_plan(c, p);
    }
  }
}

TEST(FleetPlan, FixedPutsRobotIOnStreetIModS) {
  Config c = plan_config();
  c.assignment = Assignment::fixed;
  Plan p = plan_of(c);
  check_plan(c, p);
  for (const auto& trial : p.trials)
    for (const auto& round : trial)
      for (size_t i = 0; i < round.size(); ++i) EXPECT_EQ(round[i].street, c.streets[i % c.streets.size()]);
}

TEST(FleetPlan, PermuteWithAsManyRobotsAsStreetsCoversEachStreetOncePerRound) {
  Config c = plan_config();
  c.robots = {"r1", "r2", "r3"};
  c.rounds = 6;
  c.trials = 4;
  Plan p = plan_of(c);
  check_plan(c, p);
  std::set<std::vector<std::string>> orders;
  for (const auto& trial : p.trials)
    for (const auto& round : trial) {
      std::vector<std::string> streets;
      for (const Drive& d : round) streets.push_back(d.street);
      orders.insert(streets);
      std::vector<std::string> sorted = streets;
      std::sort(sorted.begin(), sorted.end());
      std::vector<std::string> want = c.streets;
      std::sort(want.begin(), want.end());
      EXPECT_EQ(sorted, want);
    }
  EXPECT_GT(orders.size(), 1u) << "permute never permuted";
}

TEST(FleetPlan, LogsPerStreetTooSmallIsInvalid) {
  Config c = plan_config();
  c.streets = {"ALPHA", "BETA"};
  c.robots = {"r1", "r2", "r3"};  // fixed: r1, r3 on ALPHA and r2 on BETA
  c.assignment = Assignment::fixed;
  c.rounds = 3;                   // ALPHA is driven 6 times per trial
  c.logs_per_street = 5;
  Result<Plan> r = make_plan(c);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Code::invalid);
  EXPECT_NE(r.status().message().find("per_street"), std::string::npos) << r.status().message();

  c.logs_per_street = 6;
  Plan p = plan_of(c);
  check_plan(c, p);
  std::map<std::string, size_t> per;
  for (const LogSpec& l : p.logs) ++per[l.street];
  EXPECT_EQ(per["ALPHA"], 6u);
  EXPECT_EQ(per["BETA"], 6u);  // the pool is as large as asked, not as the schedule needs
}

TEST(FleetPlan, ChangeRobotFirstThenEveryone) {
  for (size_t r : {size_t(0), size_t(2)}) {
    for (Assignment a : {Assignment::permute, Assignment::random}) {
      SCOPED_TRACE(std::string(assignment_name(a)) + " change round " + std::to_string(r));
      Config c = plan_config();
      c.assignment = a;
      c.rounds = 5;
      c.conditions = {"day", "dusk", "night"};  // without the change condition itself
      c.change_robot = "r2";
      c.change_round = r;
      c.change_condition = "change";
      Plan p = plan_of(c);
      check_plan(c, p);
      for (const auto& trial : p.trials)
        for (size_t k = 0; k < trial.size(); ++k)
          for (const Drive& d : trial[k]) {
            const bool want = k > r || (k == r && d.robot == "r2");
            EXPECT_EQ(d.condition == "change", want) << "round " << k << " " << d.robot << " drives " << d.log
                                                     << " (" << d.condition << ")";
            if (!want) {
              EXPECT_NE(std::find(c.conditions.begin(), c.conditions.end(), d.condition), c.conditions.end());
            }
          }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Board

const std::vector<std::string> kThree = {"robot1", "robot2", "robot3"};

void expect_go(Board& b, const std::string& robot, State s, size_t k) {
  Board::Answer a = b.enter(robot, s, k);
  EXPECT_TRUE(a.go) << robot << " " << state_name(s) << " " << k << ": " << a.error;
  EXPECT_EQ(a.error, "") << robot;
}

void expect_wait(Board& b, const std::string& robot, State s, size_t k) {
  Board::Answer a = b.enter(robot, s, k);
  EXPECT_FALSE(a.go) << robot << " " << state_name(s) << " " << k;
  EXPECT_EQ(a.error, "") << robot << " " << state_name(s) << " " << k;
}

void expect_exit(Board& b, const std::string& robot, State s, size_t k) {
  Board::Answer a = b.exit(robot, s, k);
  EXPECT_TRUE(a.go) << robot << " exits " << state_name(s) << " " << k << ": " << a.error;
  EXPECT_EQ(a.error, "");
}

TEST(FleetBoard, StateNames) {
  for (State s : {State::mapping, State::publishing, State::trading}) EXPECT_EQ(parse_state(state_name(s)), s);
  EXPECT_FALSE(parse_state("serving").has_value());
  EXPECT_TRUE(busy(State::mapping));
  EXPECT_TRUE(busy(State::trading));
  EXPECT_FALSE(busy(State::publishing));
}

TEST(FleetBoard, NoOneEntersPublishingBeforeAllLeftMapping) {
  Board b(kThree, 2, 1);
  expect_go(b, "robot1", State::mapping, 0);
  expect_exit(b, "robot1", State::mapping, 0);
  expect_wait(b, "robot1", State::publishing, 0);
  expect_go(b, "robot2", State::mapping, 0);
  expect_exit(b, "robot2", State::mapping, 0);
  expect_wait(b, "robot1", State::publishing, 0);
  expect_wait(b, "robot2", State::publishing, 0);
  expect_go(b, "robot3", State::mapping, 0);
  expect_wait(b, "robot1", State::publishing, 0);  // robot3 is in mapping 0, not out of it
  expect_exit(b, "robot3", State::mapping, 0);
  expect_go(b, "robot1", State::publishing, 0);
  auto st = b.states();
  EXPECT_EQ(st["robot1"], std::make_pair(std::string("publishing"), size_t(0)));
  EXPECT_EQ(st["robot2"], std::make_pair(std::string("mapping"), size_t(0)));
}

TEST(FleetBoard, OneJobAdmitsOneBusyRobotButAnyNumberPublishing) {
  Board b(kThree, 2, 1);
  expect_go(b, "robot1", State::mapping, 0);
  expect_wait(b, "robot2", State::mapping, 0);
  expect_wait(b, "robot3", State::mapping, 0);
  expect_exit(b, "robot1", State::mapping, 0);
  expect_go(b, "robot2", State::mapping, 0);
  expect_wait(b, "robot3", State::mapping, 0);
  expect_exit(b, "robot2", State::mapping, 0);
  expect_go(b, "robot3", State::mapping, 0);
  expect_exit(b, "robot3", State::mapping, 0);
  // Publishing is not busy: all three at once.
  for (const std::string& r : kThree) expect_go(b, r, State::publishing, 0);
  for (const std::string& r : kThree) expect_exit(b, r, State::publishing, 0);
  // Trading is.
  expect_go(b, "robot3", State::trading, 0);
  expect_wait(b, "robot1", State::trading, 0);
  expect_exit(b, "robot3", State::trading, 0);
  expect_go(b, "robot1", State::trading, 0);
  EXPECT_EQ(b.most_busy(), 1u);
}

TEST(FleetBoard, SerialisedStateAdmitsRobotsOneByOneInFleetOrder) {
  Board b(kThree, 2, 3);
  b.serialise(State::publishing);
  for (const std::string& r : kThree) expect_go(b, r, State::mapping, 0);
  for (const std::string& r : kThree) expect_exit(b, r, State::mapping, 0);
  // robot3 and robot2 ask first, but robot1 goes first, then robot2, then robot3.
  expect_wait(b, "robot3", State::publishing, 0);
  expect_wait(b, "robot2", State::publishing, 0);
  expect_go(b, "robot1", State::publishing, 0);
  expect_wait(b, "robot2", State::publishing, 0);  // robot1 is in it, not out of it
  expect_exit(b, "robot1", State::publishing, 0);
  expect_wait(b, "robot3", State::publishing, 0);
  expect_go(b, "robot2", State::publishing, 0);
  expect_exit(b, "robot2", State::publishing, 0);
  expect_go(b, "robot3", State::publishing, 0);
  expect_exit(b, "robot3", State::publishing, 0);
  // Other states are not serialised: all three trade at once with three jobs.
  for (const std::string& r : kThree) expect_go(b, r, State::trading, 0);
  EXPECT_EQ(b.most_busy(), 3u);
  for (const std::string& r : kThree) expect_exit(b, r, State::trading, 0);
  EXPECT_EQ(b.exited(State::mapping), 3u);
  EXPECT_EQ(b.exited(State::trading), 3u);
  // And the order holds in the next round too.
  for (const std::string& r : kThree) expect_go(b, r, State::mapping, 1);
  for (const std::string& r : kThree) expect_exit(b, r, State::mapping, 1);
  expect_wait(b, "robot2", State::publishing, 1);
  expect_go(b, "robot1", State::publishing, 1);
}

TEST(FleetBoard, Errors) {
  Board b(kThree, 2, 1);
  // Out of order: trading 0 before mapping 0.
  Board::Answer a = b.enter("robot1", State::trading, 0);
  EXPECT_FALSE(a.go);
  EXPECT_NE(a.error, "");
  a = b.enter("robot1", State::mapping, 1);
  EXPECT_FALSE(a.go);
  EXPECT_NE(a.error, "");
  // Not a robot of the fleet.
  a = b.enter("robot9", State::mapping, 0);
  EXPECT_FALSE(a.go);
  EXPECT_NE(a.error.find("robot9"), std::string::npos) << a.error;
  a = b.exit("robot9", State::mapping, 0);
  EXPECT_FALSE(a.go);
  EXPECT_NE(a.error, "");
  // A semaphore beyond the rounds.
  a = b.enter("robot1", State::mapping, 2);
  EXPECT_FALSE(a.go);
  EXPECT_NE(a.error, "");
  // Leaving a step never entered.
  a = b.exit("robot1", State::mapping, 0);
  EXPECT_FALSE(a.go);
  EXPECT_NE(a.error, "");
  // Asking again for the step it is in: admitted again, and counted once.
  expect_go(b, "robot1", State::mapping, 0);
  expect_go(b, "robot1", State::mapping, 0);
  EXPECT_EQ(b.most_busy(), 1u);
  // Asking for another step while still in one.
  a = b.enter("robot1", State::publishing, 0);
  EXPECT_FALSE(a.go);
  EXPECT_NE(a.error, "");
  // Leaving another step than the one it is in.
  a = b.exit("robot1", State::publishing, 0);
  EXPECT_FALSE(a.go);
  EXPECT_NE(a.error, "");
  expect_exit(b, "robot1", State::mapping, 0);
  // A robot between steps still may not leave one it never entered.
  a = b.exit("robot2", State::mapping, 0);
  EXPECT_FALSE(a.go);
  EXPECT_NE(a.error, "");
  EXPECT_FALSE(b.finished());
}

TEST(FleetBoard, FinishedOnlyAfterEveryoneLeavesTheLastTrading) {
  Board b(kThree, 2, 1);
  EXPECT_FALSE(b.finished());
  for (size_t k = 0; k < 2; ++k)
    for (State s : {State::mapping, State::publishing, State::trading})
      for (size_t i = 0; i < kThree.size(); ++i) {
        const bool last = k == 1 && s == State::trading && i + 1 == kThree.size();
        expect_go(b, kThree[i], s, k);
        EXPECT_FALSE(b.finished());
        expect_exit(b, kThree[i], s, k);
        EXPECT_EQ(b.finished(), last) << kThree[i] << " " << state_name(s) << " " << k;
      }
  EXPECT_TRUE(b.finished());
  EXPECT_LE(b.most_busy(), 1u);
  EXPECT_EQ(b.most_busy(), 1u);
  for (const auto& [robot, st] : b.states()) EXPECT_EQ(st, std::make_pair(std::string("trading"), size_t(1))) << robot;
}

TEST(FleetBoard, ThreadedRobotsNeverExceedTheJobs) {
  const std::vector<std::string> robots = {"robot1", "robot2", "robot3", "robot4"};
  const size_t rounds = 3, jobs = 2;
  Board b(robots, rounds, jobs);
  std::mutex mu;
  std::vector<std::string> errors;
  // Our own view, updated after admission and before leaving, so it never runs ahead of the
  // board's: robots busy now (and at most), and the last step each robot is leaving.
  std::atomic<int> busy_now{0}, busy_most{0};
  std::vector<std::atomic<long long>> leaving(robots.size());
  for (auto& l : leaving) l = -1;
  auto fail = [&](std::string e) {
    std::lock_guard lock(mu);
    errors.push_back(std::move(e));
  };
  auto run = [&](size_t i) {
    const std::string& me = robots[i];
    for (size_t k = 0; k < rounds; ++k)
      for (State s : {State::mapping, State::publishing, State::trading}) {
        const long long step = static_cast<long long>(k * kStatesPerRound + size_t(s));
        for (int tries = 0;; ++tries) {
          Board::Answer a = b.enter(me, s, k);
          if (!a.error.empty()) return fail(me + ": " + a.error);
          if (a.go) break;
          if (tries > 20000) return fail(me + ": never admitted");
          std::this_thread::sleep_for(std::chrono::milliseconds(1));
        }
        for (size_t j = 0; j < robots.size(); ++j)
          if (leaving[j].load() < step - 1)
            fail(me + " entered step " + std::to_string(step) + " before " + robots[j] + " left step " +
                 std::to_string(step - 1));
        if (busy(s)) {
          int now = ++busy_now;
          for (int m = busy_most.load(); now > m && !busy_most.compare_exchange_weak(m, now);) {
          }
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(busy(s) ? 3 : 1));
        if (busy(s)) --busy_now;
        leaving[i] = step;
        Board::Answer a = b.exit(me, s, k);
        if (!a.go || !a.error.empty()) return fail(me + " exit: " + a.error);
      }
  };
  std::vector<std::thread> threads;
  for (size_t i = 0; i < robots.size(); ++i) threads.emplace_back(run, i);
  for (auto& t : threads) t.join();
  EXPECT_TRUE(errors.empty()) << errors.front();
  EXPECT_LE(b.most_busy(), jobs);
  EXPECT_GE(b.most_busy(), 1u);
  EXPECT_LE(busy_most.load(), static_cast<int>(jobs));
  EXPECT_TRUE(b.finished());
}

// ---------------------------------------------------------------------------------------------
// Cache

std::shared_ptr<const vision::Vocabulary> vocabulary() {
  static const std::shared_ptr<const vision::Vocabulary> v = []() -> std::shared_ptr<const vision::Vocabulary> {
    const std::string path = XMAP_DEFAULT_VOCABULARY;
    if (!fs::exists(path)) {
      ADD_FAILURE() << "the default vocabulary " << path << " is missing (it is built with the tree)";
      return nullptr;
    }
    std::ifstream in(path, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    auto parsed = vision::Vocabulary::parse(bytes);
    if (!parsed.ok()) {
      ADD_FAILURE() << "default vocabulary " << path << ": " << parsed.status().message();
      return nullptr;
    }
    return std::make_shared<const vision::Vocabulary>(std::move(parsed).value());
  }();
  return v;
}

// One street world for the suite (Table I, default options).
const world::World* street_world() {
  static const Result<world::World> w = world::World::make(world::MakeOptions{});
  if (!w.ok()) {
    ADD_FAILURE() << "World::make: " << w.status().message();
    return nullptr;
  }
  return &w.value();
}

Config cache_config() {
  Config c;
  c.frames = 6;
  c.spacing = 2;
  return c;
}

LogSpec cache_spec() {
  LogSpec l;
  l.id = "ST-ANNES-00";
  l.street = "ST-ANNES";
  l.condition = "day";
  l.seed = 5;
  return l;
}

vision::Localiser localiser(const std::shared_ptr<const vision::Vocabulary>& v) {
  return vision::Localiser(v, vision::FeatureParams{}, vision::LocaliserParams{});
}

// The log, made once.
const CachedLog* cached_log() {
  static const std::optional<CachedLog> log = []() -> std::optional<CachedLog> {
    auto v = vocabulary();
    const world::World* w = street_world();
    if (!v || !w) return std::nullopt;
    vision::Localiser loc = localiser(v);
    Result<CachedLog> r = make_log(*w, loc, cache_config(), cache_spec(), 2);
    if (!r.ok()) {
      ADD_FAILURE() << "make_log: " << r.status().message();
      return std::nullopt;
    }
    return std::move(r).value();
  }();
  return log ? &*log : nullptr;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void spit(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

TEST(FleetCache, WriteReadRoundTrip) {
  const CachedLog* log = cached_log();
  ASSERT_NE(log, nullptr);
  ASSERT_EQ(log->frames.size(), 6u);
  for (const CachedFrame& f : log->frames) {
    EXPECT_GT(f.features.keypoints.size(), 100u) << f.name;
    EXPECT_EQ(f.features.keypoints.size(), f.features.descriptors.count()) << f.name;
    EXPECT_FALSE(f.features.landmarks.empty()) << f.name;
    EXPECT_TRUE(f.features.edges.empty());
    EXPECT_EQ(f.features.agent, "");
  }
  testing::TempDir dir;
  const fs::path file = fs::path(dir.path()) / "ST-ANNES-00.xflog";
  Status s = write_log(*log, file);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_FALSE(fs::exists(fs::path(file.string() + ".tmp")));
  Result<CachedLog> back = read_log(file);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back->spec.id, log->spec.id);
  EXPECT_EQ(back->spec.street, log->spec.street);
  EXPECT_EQ(back->spec.condition, log->spec.condition);
  EXPECT_EQ(back->spec.seed, log->spec.seed);
  ASSERT_EQ(back->frames.size(), log->frames.size());
  for (size_t i = 0; i < log->frames.size(); ++i) {
    const CachedFrame &a = log->frames[i], &b = back->frames[i];
    EXPECT_EQ(b.name, a.name);
    EXPECT_TRUE(b.odometry == a.odometry) << a.name;
    EXPECT_TRUE(b.world_from_camera == a.world_from_camera) << a.name;
    EXPECT_EQ(b.product, a.product);
    EXPECT_EQ(b.along, a.along);
    EXPECT_TRUE(b.features == a.features) << a.name << ": agent '" << b.features.agent << "' id "
                                          << b.features.id.to_string();
  }
}

TEST(FleetCache, TruncatedOrForeignFilesAreCorruption) {
  const CachedLog* log = cached_log();
  ASSERT_NE(log, nullptr);
  testing::TempDir dir;
  const fs::path file = fs::path(dir.path()) / "log.xflog";
  ASSERT_TRUE(write_log(*log, file).ok());
  const std::string bytes = slurp(file);
  ASSERT_GT(bytes.size(), 1000u);
  const fs::path cut = fs::path(dir.path()) / "cut.xflog";
  std::vector<size_t> sizes = {0, 3, 8, 10, 20, bytes.size() - 1};
  for (size_t k = 1; k < 10; ++k) sizes.push_back(bytes.size() * k / 10);
  for (size_t n : sizes) {
    spit(cut, bytes.substr(0, n));
    Result<CachedLog> r = read_log(cut);
    ASSERT_FALSE(r.ok()) << "read a log cut to " << n << " of " << bytes.size() << " bytes";
    EXPECT_EQ(r.status().code(), Code::corruption) << n << ": " << r.status().message();
  }
  // Trailing bytes.
  spit(cut, bytes + "x");
  Result<CachedLog> trailing = read_log(cut);
  ASSERT_FALSE(trailing.ok());
  EXPECT_EQ(trailing.status().code(), Code::corruption);
  // Another magic.
  std::string foreign = bytes;
  foreign[5] = '2';
  spit(cut, foreign);
  Result<CachedLog> r = read_log(cut);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Code::corruption) << r.status().message();
  // No file.
  Result<CachedLog> none = read_log(fs::path(dir.path()) / "absent.xflog");
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().code(), Code::not_found);
}

struct Drives {
  std::vector<vision::FrameOutcome> first, second;
  PatchInput patch;
};

// Drives the frames with an empty map (recording), then again against what it recorded.
Drives drive_twice(const std::shared_ptr<const vision::Vocabulary>& v, const std::vector<vision::ForayFrame>& frames) {
  Drives out;
  vision::ExperienceOptions eo;
  eo.agent = "t";
  eo.seed = 9;
  vision::Localiser empty = localiser(v);
  vision::Foray first(empty, eo);
  for (const vision::ForayFrame& f : frames) first.step(f);
  out.first = first.outcomes();
  out.patch = first.patch();
  vision::Localiser map = localiser(v);
  for (const auto& ins : out.patch.inserts) {
    Node n = ins.node;
    Status s = canonicalize(n);
    EXPECT_TRUE(s.ok()) << s.message();
    map.add(n);
  }
  vision::Foray second(map, eo);
  for (const vision::ForayFrame& f : frames) second.step(f);
  out.second = second.outcomes();
  return out;
}

void expect_same_outcomes(const std::vector<vision::FrameOutcome>& cached,
                          const std::vector<vision::FrameOutcome>& direct) {
  ASSERT_EQ(cached.size(), direct.size());
  for (size_t i = 0; i < cached.size(); ++i) {
    const vision::FrameOutcome &c = cached[i], &d = direct[i];
    SCOPED_TRACE("frame " + std::to_string(i));
    EXPECT_EQ(c.name, d.name);
    EXPECT_EQ(c.localisation.ok, d.localisation.ok);
    EXPECT_EQ(c.localisation.node, d.localisation.node);
    EXPECT_EQ(c.localisation.inliers, d.localisation.inliers);
    EXPECT_EQ(c.own, d.own);
    EXPECT_EQ(c.added, d.added);
    EXPECT_EQ(c.node, d.node);
    EXPECT_TRUE(c.odometry == d.odometry);
  }
}

TEST(FleetCache, EbnDrivesACachedLogAsItDrivesTheRenderedFrames) {
  auto v = vocabulary();
  const world::World* w = street_world();
  const CachedLog* made = cached_log();
  ASSERT_TRUE(v && w && made);
  const Config config = cache_config();
  const LogSpec spec = cache_spec();

  // The cached frames, as the runner reads them: through the file.
  testing::TempDir dir;
  const fs::path file = fs::path(dir.path()) / "log.xflog";
  ASSERT_TRUE(write_log(*made, file).ok());
  Result<CachedLog> log = read_log(file);
  ASSERT_TRUE(log.ok()) << log.status().message();
  vision::Localiser loc = localiser(v);
  std::vector<vision::ForayFrame> cached;
  for (size_t i = 0; i < log->frames.size(); ++i) cached.push_back(foray_frame(log->frames[i], loc, i));

  // The same frames rendered and extracted here.
  Result<world::Foray> foray = world::plan_foray(*w, foray_options(config, spec));
  ASSERT_TRUE(foray.ok()) << foray.status().message();
  ASSERT_EQ(foray->frames.size(), 6u);
  world::Renderer renderer(*w);
  const vision::Intrinsics k = intrinsics_of(renderer.camera());
  std::vector<vision::ForayFrame> direct;
  for (size_t i = 0; i < foray->frames.size(); ++i) {
    const world::ForayFrame& wf = foray->frames[i];
    cv::Mat depth;
    cv::Mat gray = renderer.render(*foray, i, &depth);
    vision::ForayFrame f;
    f.view = loc.make_view(gray, k, &depth, nullptr);
    f.name = wf.name;
    if (i > 0) f.odometry = wf.odometry;
    if (!wf.product.empty()) f.product = wf.product;
    f.time = double(i);
    const Pose& p = wf.world_from_camera;
    f.quality = {{"truth_tx", p.translation.x()}, {"truth_ty", p.translation.y()}, {"truth_tz", p.translation.z()},
                 {"truth_qw", p.rotation.w()},    {"truth_qx", p.rotation.x()},    {"truth_qy", p.rotation.y()},
                 {"truth_qz", p.rotation.z()}};
    direct.push_back(std::move(f));
  }
  ASSERT_EQ(cached.size(), direct.size());
  for (size_t i = 0; i < cached.size(); ++i) {
    EXPECT_EQ(cached[i].name, direct[i].name);
    EXPECT_EQ(cached[i].view.features.keypoints, direct[i].view.features.keypoints) << i;
    EXPECT_EQ(cached[i].view.features.descriptors, direct[i].view.features.descriptors) << i;
    EXPECT_TRUE(cached[i].view.bow == direct[i].view.bow) << i;
    EXPECT_TRUE(cached[i].view.direct == direct[i].view.direct) << i;
  }

  Drives from_cache = drive_twice(v, cached);
  Drives from_frames = drive_twice(v, direct);
  {
    SCOPED_TRACE("first drive");
    expect_same_outcomes(from_cache.first, from_frames.first);
  }
  {
    SCOPED_TRACE("second drive");
    expect_same_outcomes(from_cache.second, from_frames.second);
  }
  // The recorded experiences are the same nodes.
  ASSERT_EQ(from_cache.patch.inserts.size(), from_frames.patch.inserts.size());
  for (size_t i = 0; i < from_cache.patch.inserts.size(); ++i)
    EXPECT_TRUE(from_cache.patch.inserts[i].node == from_frames.patch.inserts[i].node) << "insert " << i;

  // And the comparison means something: the first drive records, the second localises.
  for (const Drives* d : {&from_cache, &from_frames}) {
    size_t added = 0, localised = 0;
    for (const auto& o : d->first) added += o.added;
    for (const auto& o : d->second) localised += o.localisation.ok;
    EXPECT_GE(added, 1u);
    EXPECT_GE(localised, 1u);
    RecordProperty(d == &from_cache ? "cached_added" : "rendered_added", static_cast<int>(added));
    RecordProperty(d == &from_cache ? "cached_localised" : "rendered_localised", static_cast<int>(localised));
    for (const auto& o : d->first) EXPECT_FALSE(o.localisation.ok) << "localised against an empty map";
  }
}

TEST(FleetCache, LogFileNamesTellDrivesOfOneIdApart) {
  LogSpec a{"ST-ANNES-03", "ST-ANNES", "dusk", 0x1f2e};
  LogSpec b = a, c = a;
  b.condition = "dawn";
  c.seed = 0x1f2f;
  EXPECT_EQ(log_file_name(a), "ST-ANNES-03-dusk-1f2e.xflog");
  EXPECT_NE(log_file_name(a), log_file_name(b));
  EXPECT_NE(log_file_name(a), log_file_name(c));
}

TEST(FleetCache, KeyMovesWithWhatFeaturesDependOn) {
  const Config a = cache_config();
  const std::string features = vision::FeatureParams{}.serialize();
  const std::string key = cache_key(a, features, "vocab-oid");
  EXPECT_EQ(key, cache_key(a, features, "vocab-oid"));
  Config b = a;
  b.spacing = 2.5;
  EXPECT_NE(cache_key(b, features, "vocab-oid"), key);
  Config c = a;
  c.frames = 7;
  EXPECT_NE(cache_key(c, features, "vocab-oid"), key);
  Config d = a;
  d.world_seed = 2;
  EXPECT_NE(cache_key(d, features, "vocab-oid"), key);
  EXPECT_NE(cache_key(a, features, "another-oid"), key);
  vision::FeatureParams fp;
  fp.features = 1500;
  EXPECT_NE(cache_key(a, fp.serialize(), "vocab-oid"), key);
  // What the features do not depend on leaves the key alone.
  Config e = a;
  e.trials = 9;
  e.seed = 77;
  EXPECT_EQ(cache_key(e, features, "vocab-oid"), key);
}

}  // namespace
}  // namespace xmap::fleet
