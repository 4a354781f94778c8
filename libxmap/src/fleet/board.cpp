#include "xmap/fleet/board.h"

#include <fmt/format.h>

namespace xmap::fleet {

const char* state_name(State s) {
  switch (s) {
    case State::mapping: return "mapping";
    case State::publishing: return "publishing";
    case State::trading: return "trading";
  }
  return "?";
}

std::optional<State> parse_state(const std::string& name) {
  for (State s : {State::mapping, State::publishing, State::trading})
    if (name == state_name(s)) return s;
  return std::nullopt;
}

Board::Board(std::vector<std::string> robots, size_t rounds, size_t jobs)
    : robots_(std::move(robots)), rounds_(rounds), jobs_(jobs ? jobs : 1) {
  for (const std::string& r : robots_) exited_[r] = -1;
}

void Board::serialise(State state) {
  std::lock_guard lock(mu_);
  serial_[size_t(state)] = true;
}

Board::Answer Board::enter(const std::string& robot, State state, size_t semaphore) {
  std::lock_guard lock(mu_);
  auto e = exited_.find(robot);
  if (e == exited_.end()) return {false, fmt::format("'{}' is not a robot of this fleet", robot)};
  if (semaphore >= rounds_) return {false, fmt::format("semaphore {} is beyond the {} rounds", semaphore, rounds_)};
  const long long s = step(state, semaphore);
  if (auto in = inside_.find(robot); in != inside_.end()) {
    if (in->second == s) return {true, ""};  // asked again: its first answer was lost
    return {false, fmt::format("'{}' asks for {} {} while still in step {}", robot, state_name(state), semaphore, in->second)};
  }
  if (s != e->second + 1)
    return {false, fmt::format("'{}' asks for {} {} out of order (last left step {})", robot, state_name(state),
                               semaphore, e->second)};
  for (const auto& [other, last] : exited_)
    if (last < s - 1) return {false, ""};  // the entry point: wait for the slowest
  if (serial_[size_t(state)]) {
    for (const std::string& before : robots_) {
      if (before == robot) break;
      if (exited_[before] < s) return {false, ""};  // its turn has not come
    }
  }
  if (busy(state) && busy_ >= jobs_) return {false, ""};
  inside_[robot] = s;
  if (busy(state)) most_busy_ = std::max(most_busy_, ++busy_);
  return {true, ""};
}

Board::Answer Board::exit(const std::string& robot, State state, size_t semaphore) {
  std::lock_guard lock(mu_);
  const long long s = step(state, semaphore);
  auto in = inside_.find(robot);
  if (in == inside_.end() || in->second != s) {
    if (exited_.count(robot) && exited_[robot] == s) return {true, ""};  // said twice
    return {false, fmt::format("'{}' leaves {} {} without being in it", robot, state_name(state), semaphore)};
  }
  inside_.erase(in);
  exited_[robot] = s;
  if (busy(state)) --busy_;
  return {true, ""};
}

bool Board::finished() const {
  std::lock_guard lock(mu_);
  const long long last = static_cast<long long>(rounds_ * kStatesPerRound) - 1;
  for (const auto& [r, e] : exited_)
    if (e < last) return false;
  return true;
}

size_t Board::exited(State state) const {
  std::lock_guard lock(mu_);
  const long long per = static_cast<long long>(kStatesPerRound), first = static_cast<long long>(state);
  size_t n = 0;
  for (const auto& [r, e] : exited_)
    if (e >= first) n += size_t((e - first) / per + 1);
  return n;
}

size_t Board::most_busy() const {
  std::lock_guard lock(mu_);
  return most_busy_;
}

std::map<std::string, std::pair<std::string, size_t>> Board::states() const {
  std::lock_guard lock(mu_);
  std::map<std::string, std::pair<std::string, size_t>> out;
  for (const auto& [r, e] : exited_) {
    long long s = inside_.count(r) ? inside_.at(r) : e;
    if (s < 0) {
      out[r] = {"idle", 0};
    } else {
      const long long per = static_cast<long long>(kStatesPerRound);
      out[r] = {state_name(State(s % per)), size_t(s / per)};
    }
  }
  return out;
}

}  // namespace xmap::fleet
