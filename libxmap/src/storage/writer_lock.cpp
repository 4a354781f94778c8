#include "xmap/storage/writer_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstring>
#include <map>
#include <mutex>
#include <thread>

namespace xmap {

namespace {

constexpr const char* kFileName = "xmap-writer";
// A lock file whose mtime is this much older than the journal entry that names it was not made
// by the journalled update: file systems keep mtimes coarser than the clock.
constexpr int64_t kSlackNs = 2'000'000'000;

std::string with_slash(std::string dir) {
  if (!dir.empty() && dir.back() != '/') dir += '/';
  return dir;
}

int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

Status errno_error(std::string_view what, const std::string& path) {
  return Error(Code::io, "{} '{}': {}", what, path, std::strerror(errno));
}

Status write_file_at_start(int fd, const std::string& text, const std::string& path) {
  if (::ftruncate(fd, 0) != 0) return errno_error("unable to truncate", path);
  size_t done = 0;
  while (done < text.size()) {
    ssize_t n = ::pwrite(fd, text.data() + done, text.size() - done, off_t(done));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return errno_error("unable to write", path);
    done += size_t(n);
  }
  return Status::Ok();
}

std::string read_whole(int fd) {
  std::string out;
  char buf[4096];
  for (off_t off = 0;;) {
    ssize_t n = ::pread(fd, buf, sizeof buf, off);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    out.append(buf, size_t(n));
    off += n;
  }
  return out;
}

}  // namespace

struct WriterLock::State {
  std::string git_dir;
  std::string path;
  int fd = -1;
  off_t pid_line = 0;  // the journal follows the holder's "pid N" line
  ~State() {
    if (fd >= 0) {
      // Released cleanly: nothing for the next holder to recover.
      (void)::ftruncate(fd, 0);
      ::close(fd);  // drops the flock
    }
  }
};

namespace {

std::mutex registry_mu;
std::map<std::string, std::weak_ptr<WriterLock::State>>& registry() {
  static std::map<std::string, std::weak_ptr<WriterLock::State>> r;
  return r;
}

std::shared_ptr<WriterLock::State> find(const std::string& git_dir) {
  std::lock_guard<std::mutex> g(registry_mu);
  auto it = registry().find(with_slash(git_dir));
  return it == registry().end() ? nullptr : it->second.lock();
}

// The journal: "updating NS\n" then one lock file path (relative to the git dir) a line.
void recover(const std::string& git_dir, const std::string& journal, std::vector<std::string>* removed) {
  static constexpr std::string_view kTag = "updating ";
  size_t nl = journal.find('\n');
  if (journal.compare(0, kTag.size(), kTag) != 0 || nl == std::string::npos) return;
  int64_t since = 0;
  auto [p, ec] = std::from_chars(journal.data() + kTag.size(), journal.data() + nl, since);
  if (ec != std::errc() || p != journal.data() + nl) return;
  for (size_t at = nl + 1; at < journal.size();) {
    size_t end = journal.find('\n', at);
    if (end == std::string::npos) break;  // a torn last line names nothing safely
    std::string rel = journal.substr(at, end - at);
    at = end + 1;
    if (rel.empty() || rel.find("..") != std::string::npos || rel.size() < 5 ||
        rel.compare(rel.size() - 5, 5, ".lock") != 0)
      continue;
    std::string path = git_dir + rel;
    struct stat st {};
    if (::lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) continue;
    int64_t mtime = int64_t(st.st_mtim.tv_sec) * 1'000'000'000 + st.st_mtim.tv_nsec;
    if (mtime + kSlackNs < since) continue;  // older than the update: somebody else's
    if (::unlink(path.c_str()) == 0 && removed) removed->push_back(path);
  }
}

}  // namespace

WriterLock::WriterLock(std::shared_ptr<State> state) : state_(std::move(state)) {}
WriterLock::WriterLock(WriterLock&&) noexcept = default;
WriterLock& WriterLock::operator=(WriterLock&&) noexcept = default;
WriterLock::~WriterLock() = default;

Result<WriterLock> WriterLock::acquire(const std::string& git_dir, std::chrono::milliseconds timeout,
                                       std::vector<std::string>* removed) {
  std::string dir = with_slash(git_dir);
  if (auto held = find(dir)) return WriterLock(held);
  auto state = std::make_shared<State>();
  state->git_dir = dir;
  state->path = dir + kFileName;
  state->fd = ::open(state->path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (state->fd < 0) return errno_error("unable to open", state->path);
  auto deadline = std::chrono::steady_clock::now() + timeout;
  auto pause = std::chrono::milliseconds(2);
  for (;;) {
    if (::flock(state->fd, LOCK_EX | LOCK_NB) == 0) break;
    if (errno == EINTR) continue;
    if (errno != EWOULDBLOCK) return errno_error("unable to lock", state->path);
    if (std::chrono::steady_clock::now() >= deadline) {
      std::string holder = read_whole(state->fd);
      std::string pid = holder.rfind("pid ", 0) == 0 ? holder.substr(4, holder.find('\n') - 4) : "";
      return Error(Code::locked, "another xmap process{} is writing '{}' (gave up after {} ms; see xmap.lockTimeout)",
                   pid.empty() ? "" : " (pid " + pid + ")", git_dir, timeout.count());
    }
    std::this_thread::sleep_for(std::min(pause, std::chrono::duration_cast<std::chrono::milliseconds>(
                                                    deadline - std::chrono::steady_clock::now()) +
                                                    std::chrono::milliseconds(1)));
    pause = std::min(pause * 2, std::chrono::milliseconds(50));
  }
  // A journal left behind means its writer died between creating lock files and renaming them.
  std::string journal = read_whole(state->fd);
  size_t nl = journal.find('\n');
  if (nl != std::string::npos) recover(dir, journal.substr(nl + 1), removed);
  std::string pid = fmt::format("pid {}\n", ::getpid());
  XMAP_TRY(write_file_at_start(state->fd, pid, state->path));
  state->pid_line = off_t(pid.size());
  {
    std::lock_guard<std::mutex> g(registry_mu);
    registry()[dir] = state;
  }
  return WriterLock(state);
}

bool WriterLock::held(const std::string& git_dir) { return find(git_dir) != nullptr; }

Status WriterLock::begin_ref_update(const std::string& git_dir, const std::vector<std::string>& lock_files) {
  auto state = find(git_dir);
  if (!state) return Status::Ok();
  std::string text = fmt::format("updating {}\n", now_ns());
  for (const std::string& f : lock_files) text += f + "\n";
  Status s;
  for (size_t done = 0; s.ok() && done < text.size();) {
    ssize_t n = ::pwrite(state->fd, text.data() + done, text.size() - done, state->pid_line + off_t(done));
    if (n < 0 && errno != EINTR) s = errno_error("unable to write", state->path);
    if (n > 0) done += size_t(n);
  }
  // The journal must be on disk before the lock files it names can be.
  if (s.ok() && ::fdatasync(state->fd) != 0) s = errno_error("unable to fsync", state->path);
  if (!s.ok()) end_ref_update(git_dir);
  return s;
}

void WriterLock::end_ref_update(const std::string& git_dir) {
  // Truncating needs no space on a full disk, so the journal goes whatever happened.
  if (auto state = find(git_dir)) (void)::ftruncate(state->fd, state->pid_line);
}

std::vector<std::string> ref_lock_files(const std::string& ref) {
  std::vector<std::string> out{ref + ".lock", "logs/" + ref + ".lock"};
  // libgit2 logs the update of HEAD's branch in HEAD's log too.
  if (ref.rfind("refs/heads/", 0) == 0) out.push_back("logs/HEAD.lock");
  return out;
}

}  // namespace xmap
