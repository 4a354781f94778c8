// What a fleet experiment drives: a pool of logs per street (one drive each under a condition,
// the stand-in for the RobotCar logs the paper assigns to robots), and for each trial which
// robot drives which log in each round. Pure functions of the configuration: the same seed
// gives the same plan on every machine.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "xmap/fleet/config.h"
#include "xmap/status.h"

namespace xmap::fleet {

struct LogSpec {
  std::string id;         // "BROAD-03", or "BROAD-change-01" for the mid-run condition
  std::string street;
  std::string condition;
  uint64_t seed = 0;      // the foray's seed (world::ForayOptions::seed)
};

struct Drive {
  std::string robot;
  std::string log;        // LogSpec::id
  std::string street, condition;
};

struct Plan {
  std::vector<LogSpec> logs;  // sorted by id
  // trials[t][round][i]: robot config.robots[i]'s drive in that round of trial t.
  std::vector<std::vector<std::vector<Drive>>> trials;
  const LogSpec* find(const std::string& id) const;
};

// Builds the pool and every trial's schedule. Within a trial each log is driven at most once
// (two robots never see the very same frames); the pool of a street is as large as the
// configuration asks (logs.per_street) or, by default, as the busiest trial needs. Code::invalid
// when logs.per_street is too small for the schedule.
Result<Plan> make_plan(const Config& config);

}  // namespace xmap::fleet
