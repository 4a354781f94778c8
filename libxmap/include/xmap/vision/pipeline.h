// Frames through the localiser on every core: `workers` threads make views (decode, extract,
// quantise) ahead of the caller, who consumes them strictly in order (localisation and the map
// are sequential). At most `depth` views wait at once, so memory stays bounded on long forays.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <exception>
#include <functional>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

namespace xmap::vision {

// make(i) for i in [0, n) on the workers; consume(i, value) on the calling thread in order.
// make may return nullopt to end the stream early (a source that ran out); consume returning
// false stops it too. Exceptions in make are rethrown to the caller.
template <typename T>
void pipeline(size_t n, unsigned workers, size_t depth, const std::function<std::optional<T>(size_t)>& make,
              const std::function<bool(size_t, T&&)>& consume) {
  if (workers == 0) {
    for (size_t i = 0; i < n; ++i) {
      std::optional<T> v = make(i);
      if (!v || !consume(i, std::move(*v))) return;
    }
    return;
  }
  struct Slot {
    bool done = false;
    std::optional<T> value;
  };
  std::mutex mu;
  std::condition_variable cv;
  std::deque<Slot> window;  // slots [base, base + window.size())
  size_t base = 0, next = 0;
  bool stop = false;
  std::exception_ptr error;
  auto work = [&] {
    for (;;) {
      size_t i;
      {
        std::unique_lock lock(mu);
        cv.wait(lock, [&] { return stop || next >= n || next < base + depth; });
        if (stop || next >= n) return;
        i = next++;
        window.emplace_back();
      }
      std::optional<T> v;
      try {
        v = make(i);
      } catch (...) {
        std::lock_guard lock(mu);
        if (!error) error = std::current_exception();
        stop = true;
      }
      std::lock_guard lock(mu);
      if (i >= base) {
        window[i - base].value = std::move(v);
        window[i - base].done = true;
      }
      cv.notify_all();
    }
  };
  std::vector<std::thread> pool;
  for (unsigned w = 0; w < workers; ++w) pool.emplace_back(work);
  for (size_t i = 0; i < n; ++i) {
    std::optional<T> v;
    {
      std::unique_lock lock(mu);
      cv.wait(lock, [&] { return stop || (!window.empty() && window.front().done); });
      if (stop) break;
      v = std::move(window.front().value);
      window.pop_front();
      ++base;
      cv.notify_all();
    }
    if (!v || !consume(i, std::move(*v))) {
      std::lock_guard lock(mu);
      stop = true;
      cv.notify_all();
      break;
    }
  }
  {
    std::lock_guard lock(mu);
    stop = true;
    cv.notify_all();
  }
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace xmap::vision
