// The fleet's synchronisation board (Section VII): every robot is a finite-state machine that
// publishes only its state θ and a semaphore ψ counting the iterations of that state. The
// board admits a robot into (θ, ψ) only when every robot has left the state before it in the
// cycle (the entry and exit synchronisation points), and lets at most `jobs` robots work at
// once in the busy states. What a robot then does depends on nothing but its inputs and the
// states its peers published, so a run is the same for any `jobs` and any network latency.
// Thread-safe; no I/O.
#pragma once

#include <cstddef>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace xmap::fleet {

// The states of a round, in order. Mapping (driving a foray, recording by EBN) and trading
// (sampling, tendering, purchasing, merging: xmap trade) are busy; publishing (freezing what
// xmap serve --published serves) is not. Serving runs throughout in each robot's server.
enum class State { mapping = 0, publishing = 1, trading = 2 };
inline constexpr size_t kStatesPerRound = 3;
const char* state_name(State s);
std::optional<State> parse_state(const std::string& name);
inline bool busy(State s) { return s != State::publishing; }

class Board {
 public:
  Board(std::vector<std::string> robots, size_t rounds, size_t jobs);

  // Robots enter `state` one at a time, in the order of `robots`: each only after every robot
  // before it has left the step (and whatever `jobs` is). CENTRAL pushes its forays this way,
  // so that what the server holds after each push is the same in every run.
  void serialise(State state);

  // Asks to enter (state, semaphore = round). True when admitted: every robot has exited the
  // step before (the previous state of this round, or trading of the last round) and a job is
  // free for a busy state. A robot asking again for the step it is in is admitted again.
  // False (ask again later) otherwise; an error text for a robot or step out of order.
  struct Answer {
    bool go = false;
    std::string error;
  };
  Answer enter(const std::string& robot, State state, size_t semaphore);
  // Leaves (state, semaphore); the robot must be in it.
  Answer exit(const std::string& robot, State state, size_t semaphore);

  // Every robot has exited the last step.
  bool finished() const;
  // How many (robot, round) pairs have left `state`: forays driven, trades made (progress).
  size_t exited(State state) const;
  // The largest number of robots ever busy at once (a test checks it never passes `jobs`).
  size_t most_busy() const;
  // (θ, ψ) of each robot as last published, "idle" before the first.
  std::map<std::string, std::pair<std::string, size_t>> states() const;

 private:
  static long long step(State s, size_t semaphore) { return static_cast<long long>(semaphore * kStatesPerRound + size_t(s)); }
  mutable std::mutex mu_;
  std::vector<std::string> robots_;
  size_t rounds_, jobs_;
  bool serial_[kStatesPerRound] = {false, false, false};
  std::map<std::string, long long> exited_;   // the last step each robot exited; -1 none
  std::map<std::string, long long> inside_;   // the step a robot is in; absent when between
  size_t busy_ = 0, most_busy_ = 0;
};

}  // namespace xmap::fleet
