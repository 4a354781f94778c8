// Child processes and local ports, for the commands that run others: xmap serve (its git
// daemon) and xmap fleet (robots, servers, xmap trade, git).
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common.h"

namespace xmap::cli {

// The directory of this executable (/proc/self/exe), empty when unreadable.
std::filesystem::path executable_dir();

// Starts `argv` (argv[0] a path) with stdin from /dev/null, in `cwd` (empty: here), with `env`
// ("KEY=VALUE") set over this process's environment, and stdout and stderr appended to `log`
// (empty: inherited). The signal mask is emptied and SIGPIPE reset; the child gets SIGTERM
// when the thread that started it dies (PR_SET_PDEATHSIG), even by SIGKILL. Everything is
// built before fork, so the child calls only async-signal-safe functions and the caller may
// run threads. Code::io when `log` cannot be opened or fork fails; a failed exec exits 127.
Result<pid_t> spawn(const std::vector<std::string>& argv, const std::string& cwd, const std::vector<std::string>& env,
                    const std::string& log);

// Where the child's network is: in a new network namespace of its own (unshare), or in the one
// `netns` (an open /proc/PID/ns/net) names (setns). A child that cannot get there exits 125.
struct SpawnNetwork {
  bool new_netns = false;
  int netns = -1;
};
// `input` (non-empty) is a file the child reads as stdin instead of /dev/null.
Result<pid_t> spawn(const std::vector<std::string>& argv, const std::string& cwd, const std::vector<std::string>& env,
                    const std::string& log, const SpawnNetwork& network, const std::string& input = {});

struct Finished {
  int code = 0;  // exit status, or 128 + signal
  double cpu_seconds = 0;  // user + system of the child and its waited-for children
};
// Waits for `pid` (retrying on EINTR).
Finished wait_for(pid_t pid);
// spawn, then wait_for.
Result<Finished> run(const std::vector<std::string>& argv, const std::string& cwd, const std::vector<std::string>& env,
                     const std::string& log, const SpawnNetwork& network = {}, const std::string& input = {});

// The last `lines` lines of a file, each on a new line indented by two spaces (for errors that
// quote a child's log); empty when there is no such file.
std::string tail_of(const std::string& path, size_t lines = 5);

// `git --exec-path`: where git keeps its programs (git-daemon, git-upload-pack, ...).
Result<std::string> git_exec_path();
// The program `name` on PATH, then in /usr/sbin and /sbin (where ip lives); Code::not_found
// naming it when there is none.
Result<std::string> find_program(const std::string& name);

// A free TCP port on `host` (the kernel's choice), for servers that cannot report theirs (git
// daemon). Code::invalid when `host` is not an IPv4 address, Code::io when it cannot be bound.
Result<uint16_t> free_port(const std::string& host);
// Whether something accepts connections on host:port now.
bool accepts(const std::string& host, uint16_t port);

}  // namespace xmap::cli
