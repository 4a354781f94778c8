// One writer at a time per repository, and recovery from a writer that was killed.
//
// git serialises writers ref by ref: a `<ref>.lock` file made with O_EXCL, renamed over the ref
// when done. A process killed between the two leaves the lock file behind, and git refuses every
// later update of that ref until somebody removes it by hand. xmap's commands take, in addition,
// an advisory lock (flock(2)) on `$GIT_DIR/xmap-writer` for as long as they run. The kernel drops
// it when its holder exits, however it exits, so whoever holds it knows that no other xmap writes
// the repository. While a ref update is in flight the holder journals, in the same file, which
// lock files libgit2 is about to create; the next holder that finds a journal left behind knows
// its writer died mid-update and removes just those lock files, when they are as new as the
// journal. A lock file that a live git process holds is never touched.
#pragma once

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "xmap/status.h"

namespace xmap {

class WriterLock {
 public:
  // Takes the writer lock of the repository whose git directory is `git_dir`, waiting up to
  // `timeout` for another process to release it (Code::locked after that, naming its pid). In
  // one process the lock is shared: a second acquire of the same directory returns at once.
  // Lock files a killed writer left are removed; their paths are appended to `removed`.
  static Result<WriterLock> acquire(const std::string& git_dir, std::chrono::milliseconds timeout,
                                    std::vector<std::string>* removed = nullptr);

  WriterLock(WriterLock&&) noexcept;
  WriterLock& operator=(WriterLock&&) noexcept;
  ~WriterLock();

  // Whether this process holds the writer lock of `git_dir`.
  static bool held(const std::string& git_dir);
  // Journals that `lock_files` (paths under git_dir) are about to be created, when this process
  // holds the writer lock of `git_dir`; a no-op otherwise. `end_ref_update` clears the journal.
  static Status begin_ref_update(const std::string& git_dir, const std::vector<std::string>& lock_files);
  static void end_ref_update(const std::string& git_dir);

  struct State;

 private:
  explicit WriterLock(std::shared_ptr<State> state);
  std::shared_ptr<State> state_;
};

// The file libgit2 locks to update `ref` (a full ref name or HEAD) and its reflogs.
std::vector<std::string> ref_lock_files(const std::string& ref);

}  // namespace xmap
