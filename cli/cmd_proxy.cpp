// xmap proxy: a TCP proxy in front of a robot's market endpoint or git daemon that delays every
// chunk by a fixed latency and counts the bytes each way: the fleet injects network latency with
// it (tc netem does not work on these machines), and tests measure bytes on the wire.
#include <signal.h>
#include <unistd.h>

#include <charconv>
#include <filesystem>
#include <fstream>

#include "common.h"
#include "xmap/net/proxy.h"

namespace xmap::cli {
namespace {

struct ProxyArgs {
  uint16_t to = 0;
  int delay_ms = 0;
  std::string host = "127.0.0.1";
  std::string ready_file;
};

int run_proxy(Context& ctx, const ProxyArgs& a) {
  if (a.to == 0) return report(ctx, Error(Code::invalid, "--to must name the target's port"));
  if (a.delay_ms < 0 || a.delay_ms > 60000)
    return report(ctx, Error(Code::invalid, "--delay {} is not 0..60000 milliseconds", a.delay_ms));
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGINT);
  sigaddset(&stop, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);
  XMAP_ASSIGN_OR_REPORT(auto proxy, net::TcpProxy::start(a.to, std::chrono::milliseconds(a.delay_ms), a.host));
  nlohmann::json ready = {{"listen", fmt::format("{}:{}", a.host, proxy->port())},
                          {"to", fmt::format("{}:{}", a.host, a.to)},
                          {"delay_ms", a.delay_ms},
                          {"pid", ::getpid()}};
  std::string line = ready.dump() + "\n";
  *ctx.out << line << std::flush;
  if (!a.ready_file.empty()) {
    std::string tmp = a.ready_file + ".tmp";
    std::ofstream(tmp) << line;
    std::error_code ec;
    std::filesystem::rename(tmp, a.ready_file, ec);
    if (ec) return report(ctx, Error(Code::io, "unable to write '{}': {}", a.ready_file, ec.message()));
  }
  int sig = 0;
  sigwait(&stop, &sig);
  proxy->stop();
  *ctx.out << nlohmann::json{{"bytes_up", proxy->bytes_up()},
                             {"bytes_down", proxy->bytes_down()},
                             {"connections", proxy->connections()}}
                  .dump()
           << "\n"
           << std::flush;
  return kExitOk;
}

}  // namespace

void setup_proxy(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<ProxyArgs>();
  CLI::App* cmd = app.add_subcommand("proxy", "Forward a port with a fixed latency, counting bytes each way");
  cmd->add_option("--to", a->to, "The target's port on the same host")->required();
  cmd->add_option("--delay", a->delay_ms, "Milliseconds each chunk waits in each direction (default 0)");
  cmd->add_option("--host", a->host, "The host to listen on and forward to (default 127.0.0.1)");
  cmd->add_option("--ready-file", a->ready_file, "Write the ready line to this file once listening");
  cmd->callback([a, &ctx] { ctx.exit_code = run_proxy(ctx, *a); });
}

}  // namespace xmap::cli
