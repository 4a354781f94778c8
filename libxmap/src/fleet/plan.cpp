#include "xmap/fleet/plan.h"

#include <algorithm>
#include <numeric>

#include "xmap/rng.h"

namespace xmap::fleet {

const LogSpec* Plan::find(const std::string& id) const {
  auto it = std::lower_bound(logs.begin(), logs.end(), id, [](const LogSpec& l, const std::string& k) { return l.id < k; });
  return it != logs.end() && it->id == id ? &*it : nullptr;
}

namespace {

template <typename T>
void shuffle(std::vector<T>& v, Rng& rng) {  // Fisher-Yates with the library's own generator
  for (size_t i = v.size(); i > 1; --i) std::swap(v[i - 1], v[rng.below(i)]);
}

// Streams of the fleet's seed: one per purpose, so that adding one never moves another.
enum Stream : uint64_t { kConditions = 1, kForays = 2, kStreets = 3, kLogs = 4 };

bool changed(const Config& c, size_t round, const std::string& robot) {
  if (c.change_robot.empty()) return false;
  return round > c.change_round || (round == c.change_round && robot == c.change_robot);
}

}  // namespace

Result<Plan> make_plan(const Config& c) {
  const Rng root(c.seed);
  const size_t R = c.robots.size(), S = c.streets.size();
  // Streets first: trial t, round k, robot i -> street index.
  std::vector<std::vector<std::vector<size_t>>> streets(c.trials);
  for (size_t t = 0; t < c.trials; ++t) {
    Rng rng = root.fork(kStreets).fork(t);
    streets[t].resize(c.rounds);
    for (size_t k = 0; k < c.rounds; ++k) {
      std::vector<size_t>& at = streets[t][k];
      at.resize(R);
      if (c.assignment == Assignment::fixed) {
        for (size_t i = 0; i < R; ++i) at[i] = i % S;
      } else if (c.assignment == Assignment::random) {
        for (size_t i = 0; i < R; ++i) at[i] = rng.below(S);
      } else {
        std::vector<size_t> perm(S);
        std::iota(perm.begin(), perm.end(), 0);
        shuffle(perm, rng);
        for (size_t i = 0; i < R; ++i) at[i] = perm[i % S];
      }
    }
  }
  // How many logs of each (street, changed?) the busiest trial drives.
  std::map<std::pair<size_t, bool>, size_t> need;
  for (size_t t = 0; t < c.trials; ++t) {
    std::map<std::pair<size_t, bool>, size_t> n;
    for (size_t k = 0; k < c.rounds; ++k)
      for (size_t i = 0; i < R; ++i) ++n[{streets[t][k][i], changed(c, k, c.robots[i])}];
    for (const auto& [key, count] : n) need[key] = std::max(need[key], count);
  }
  Plan plan;
  std::map<std::pair<size_t, bool>, std::vector<std::string>> pool;  // log ids in pool order
  for (const auto& [key, count] : need) {
    const auto [s, is_changed] = key;
    size_t n = count;
    if (c.logs_per_street) {
      if (!is_changed && c.logs_per_street < count)
        return Error(Code::invalid,
                     "logs.per_street is {}, but a trial drives {} {} times and never drives a log twice",
                     c.logs_per_street, c.streets[s], count);
      if (!is_changed) n = c.logs_per_street;
    }
    const std::string& street = c.streets[s];
    // Conditions in turn, from a seeded shuffle of the list per street.
    std::vector<std::string> conds = c.conditions;
    Rng crng = root.fork(kConditions).fork(seed_from(street));
    shuffle(conds, crng);
    for (size_t j = 0; j < n; ++j) {
      LogSpec l;
      l.street = street;
      l.condition = is_changed ? c.change_condition : conds[j % conds.size()];
      l.id = is_changed ? fmt::format("{}-{}-{:02}", street, c.change_condition, j) : fmt::format("{}-{:02}", street, j);
      l.seed = root.fork(kForays).fork(seed_from(l.id)).next() >> 11;  // 53 bits: exact as JSON
      pool[key].push_back(l.id);
      plan.logs.push_back(std::move(l));
    }
  }
  std::sort(plan.logs.begin(), plan.logs.end(), [](const LogSpec& a, const LogSpec& b) { return a.id < b.id; });
  // Each trial takes the logs of a street in its own random order.
  plan.trials.resize(c.trials);
  for (size_t t = 0; t < c.trials; ++t) {
    std::map<std::pair<size_t, bool>, std::vector<std::string>> order = pool;
    for (auto& [key, ids] : order) {
      Rng lrng = root.fork(kLogs).fork(t).fork(key.first * 2 + key.second);
      shuffle(ids, lrng);
    }
    std::map<std::pair<size_t, bool>, size_t> used;
    plan.trials[t].resize(c.rounds);
    for (size_t k = 0; k < c.rounds; ++k)
      for (size_t i = 0; i < R; ++i) {
        std::pair<size_t, bool> key{streets[t][k][i], changed(c, k, c.robots[i])};
        const std::string& id = order[key][used[key]++];
        const LogSpec* l = plan.find(id);
        plan.trials[t][k].push_back({c.robots[i], l->id, l->street, l->condition});
      }
  }
  return plan;
}

}  // namespace xmap::fleet
