#include "process.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <sched.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>

namespace xmap::cli {

std::filesystem::path executable_dir() {
  std::error_code ec;
  std::filesystem::path p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::filesystem::path() : p.parent_path();
}

Result<pid_t> spawn(const std::vector<std::string>& argv, const std::string& cwd, const std::vector<std::string>& env,
                    const std::string& log) {
  return spawn(argv, cwd, env, log, SpawnNetwork{});
}

Result<pid_t> spawn(const std::vector<std::string>& argv, const std::string& cwd, const std::vector<std::string>& env,
                    const std::string& log, const SpawnNetwork& network, const std::string& input) {
  std::vector<std::string> envs;
  std::set<std::string> keys;
  for (const std::string& e : env) keys.insert(e.substr(0, e.find('=')));
  for (char** e = environ; *e; ++e) {
    std::string s = *e;
    if (!keys.count(s.substr(0, s.find('=')))) envs.push_back(s);
  }
  envs.insert(envs.end(), env.begin(), env.end());
  std::vector<char*> av, ev;
  std::vector<std::string> args = argv;
  for (std::string& s : args) av.push_back(s.data());
  av.push_back(nullptr);
  for (std::string& s : envs) ev.push_back(s.data());
  ev.push_back(nullptr);
  int out = -1;
  if (!log.empty()) {
    out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (out < 0) return Error(Code::io, "unable to open '{}': {}", log, std::strerror(errno));
  }
  int in = ::open(input.empty() ? "/dev/null" : input.c_str(), O_RDONLY | O_CLOEXEC);
  if (in < 0 && !input.empty()) {
    if (out >= 0) ::close(out);
    return Error(Code::io, "unable to open '{}': {}", input, std::strerror(errno));
  }
  const pid_t parent = ::getpid();
  pid_t pid = ::fork();
  if (pid < 0) {
    if (out >= 0) ::close(out);
    if (in >= 0) ::close(in);
    return Error(Code::io, "unable to start '{}': {}", argv[0], std::strerror(errno));
  }
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (::getppid() != parent) ::_exit(127);
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    ::signal(SIGPIPE, SIG_DFL);
    if (in >= 0) ::dup2(in, 0);
    if (out >= 0) {
      ::dup2(out, 1);
      ::dup2(out, 2);
    }
    if (!cwd.empty() && ::chdir(cwd.c_str()) != 0) ::_exit(126);
    if (network.new_netns && ::unshare(CLONE_NEWNET) != 0) ::_exit(125);
    if (network.netns >= 0 && ::setns(network.netns, CLONE_NEWNET) != 0) ::_exit(125);
    ::execve(av[0], av.data(), ev.data());
    ::_exit(127);
  }
  if (out >= 0) ::close(out);
  if (in >= 0) ::close(in);
  return pid;
}

Finished wait_for(pid_t pid) {
  int status = 0;
  rusage ru{};
  while (::wait4(pid, &status, 0, &ru) < 0 && errno == EINTR) {
  }
  Finished f;
  f.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  f.cpu_seconds = double(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) + double(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec) * 1e-6;
  return f;
}

Result<Finished> run(const std::vector<std::string>& argv, const std::string& cwd, const std::vector<std::string>& env,
                     const std::string& log, const SpawnNetwork& network, const std::string& input) {
  XMAP_ASSIGN(pid_t pid, spawn(argv, cwd, env, log, network, input));
  return wait_for(pid);
}

std::string tail_of(const std::string& path, size_t lines) {
  std::ifstream f(path);
  std::vector<std::string> all;
  for (std::string l; std::getline(f, l);) all.push_back(l);
  std::string out;
  for (size_t i = all.size() > lines ? all.size() - lines : 0; i < all.size(); ++i) out += "\n  " + all[i];
  return out;
}

Result<uint16_t> free_port(const std::string& host) {
  int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return Error(Code::io, "unable to open a socket: {}", std::strerror(errno));
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = 0;
  if (::inet_pton(AF_INET, host.c_str(), &a.sin_addr) != 1) {
    ::close(fd);
    return Error(Code::invalid, "'{}' is not an IPv4 address to listen on", host);
  }
  socklen_t len = sizeof a;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    int e = errno;
    ::close(fd);
    return Error(Code::io, "unable to bind {}: {}", host, std::strerror(e));
  }
  ::close(fd);
  return ntohs(a.sin_port);
}

bool accepts(const std::string& host, uint16_t port) {
  int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return false;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  ::inet_pton(AF_INET, host.c_str(), &a.sin_addr);
  bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  ::close(fd);
  return ok;
}

// `git --exec-path`: where git keeps its programs.
Result<std::string> git_exec_path() {
  FILE* p = ::popen("git --exec-path 2>/dev/null", "r");
  if (!p) return Error(Code::io, "unable to run git: {}", std::strerror(errno));
  char buf[4096];
  std::string out;
  while (size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  int rc = ::pclose(p);
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  if (rc != 0 || out.empty()) return Error(Code::io, "git --exec-path failed: is git installed?");
  return out;
}

Result<std::string> find_program(const std::string& name) {
  const char* env = std::getenv("PATH");
  std::string path = std::string(env ? env : "/usr/bin:/bin") + ":/usr/sbin:/sbin";
  for (size_t at = 0; at <= path.size();) {
    size_t colon = path.find(':', at);
    if (colon == std::string::npos) colon = path.size();
    std::string dir = path.substr(at, colon - at);
    at = colon + 1;
    if (dir.empty()) continue;
    std::string candidate = dir + "/" + name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return Error(Code::not_found, "'{}' is not installed (not on PATH, nor in /usr/sbin or /sbin)", name);
}

}  // namespace xmap::cli
