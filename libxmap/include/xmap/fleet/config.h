// A fleet experiment, as FLEET.yaml describes it (man xmap-fleet(1), FLEET.yaml, has the reference):
// which robots drive which streets of the street world under which conditions, and the arms
// compared, single-robot EBN against the trading strategies of Section V. Values only: the
// runner (cli/cmd_fleet.cpp) turns them into processes.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "xmap/status.h"

namespace xmap::fleet {

// How robots are put on streets in each round.
enum class Assignment {
  permute,  // each round a random permutation of the streets over the robots (wrapping)
  fixed,    // robot i always on street i mod S
  random,   // each robot an independent random street each round
};
const char* assignment_name(Assignment a);

// One arm of the experiment: how robots trade after each foray.
struct Arm {
  std::string name;      // as written: ebn, all, bandit-explore, bandit-exploit,
                         // bandit-explore-exploit, central (optionally NAME:tag for variants)
  std::string strategy;  // xmap trade's --strategy; empty for ebn (no trading at all)
  bool trades() const { return !strategy.empty(); }
};

// Robots on hosts of their own, started by a launch command the operator names (ssh, a
// cluster's job runner, nsenter): FLEET.yaml's `hosts:`. The coordinator runs
// `launch... program fleet robot --board BOARD:PORT --name ROBOT --run RUN`, with {robot} and
// {address} in `launch` replaced; every host must see the coordinator's --out directory (and
// --cache) at the same path, as on a shared file system.
struct HostsConfig {
  std::string board;                           // the IPv4 address the board listens on, that every robot reaches
  std::vector<std::string> launch;             // the command's first words; empty: hosts are not in use
  std::string program;                         // the robot's xmap-vision on the hosts (empty: the coordinator's)
  std::map<std::string, std::string> address;  // robot -> the IPv4 address its servers listen on
  bool enabled() const { return !launch.empty(); }
};

struct Config {
  std::string name = "fleet";
  // The world: made from `world_seed` (Table I), or loaded from `world_dir` when given.
  uint64_t world_seed = 1;
  std::string world_dir;
  std::vector<std::string> streets;
  std::vector<std::string> robots;  // names; `robots: N` gives robot1..robotN
  size_t rounds = 4;                // forays per robot, each followed by a trade
  // The pool of logs each street has: `logs_per_street` drives, conditions taken in turn from
  // `conditions` (after a seeded shuffle), at most `frames` frames each (0: the whole street),
  // `spacing` metres apart.
  size_t logs_per_street = 0;  // 0: as many as one trial drives the street
  std::vector<std::string> conditions = {"day", "dawn", "dusk", "overcast", "sun", "fog", "rain", "night", "change"};
  size_t frames = 0;
  double spacing = 2.0;
  Assignment assignment = Assignment::permute;
  std::vector<Arm> arms;
  // The repositories' Γ_M choice policy (xmap init --choice) and the trade's parameters.
  std::string choice = "memory";
  std::string shopping;  // empty: the whole map; else current, window or recommend
  unsigned window = 1;
  size_t budget = 65536;
  unsigned max_features = 0;
  double epsilon = 0.1;
  std::string exploit = "tender";
  // One-way delay a proxy in front of each robot's server adds, milliseconds (0: no delay;
  // the proxy is there all the same, counting bytes).
  unsigned latency_ms = 0;
  bool netns = false;  // each robot in a network namespace of its own (root only)
  HostsConfig hosts;   // each robot on a host of its own (exclusive with netns)
  size_t trials = 5;
  uint64_t seed = 1;
  // The round (0-based) from which `change_robot` alone drives `change_condition`: the robot
  // whose data becomes the most useful mid-run (case study 4). Empty: none.
  std::string change_robot;
  size_t change_round = 0;
  std::string change_condition = "change";
};

// Parses FLEET.yaml. Code::invalid naming `source`, the line and the key for a syntax error,
// an unknown key (a typo must not pass silently), a value of the wrong type or out of range,
// an unknown arm, a robot named twice, or `hosts` that leave a robot without an address.
// Streets and conditions are checked against the world by the runner, which has it.
Result<Config> parse_config(std::string_view text, std::string_view source);

// The arms xmap knows: ebn and the strategies of xmap trade.
const std::vector<std::string>& known_arms();

}  // namespace xmap::fleet
