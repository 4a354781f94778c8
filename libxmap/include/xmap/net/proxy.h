// A TCP proxy that delays and counts: the fleet puts one in front of a robot's server (HTTP or
// git daemon) to give a link latency, and tests put one in front of anything to measure the
// bytes that really crossed the wire. It knows nothing of the protocol it carries.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "xmap/status.h"

namespace xmap::net {

class TcpProxy {
 public:
  // Listens on an ephemeral port of `host` and forwards every connection it accepts to
  // `host`:`target_port`. Each chunk read from either side is written to the other no earlier
  // than `delay` after it was read, in order (so a request-reply exchange takes at least two
  // delays). When one side sends EOF, the other is half-closed (shutdown(SHUT_WR)) once the
  // data before the EOF has been delivered; when both directions are done, or either side
  // fails or the target refuses the connection, both sockets are closed. At most 4 MiB wait
  // in each direction of a connection; beyond that the proxy stops reading that side.
  // Code::io when `host` cannot be resolved or bound.
  static Result<std::unique_ptr<TcpProxy>> start(uint16_t target_port, std::chrono::milliseconds delay,
                                                 const std::string& host = "127.0.0.1");
  ~TcpProxy();  // stop()s
  TcpProxy(const TcpProxy&) = delete;
  TcpProxy& operator=(const TcpProxy&) = delete;

  uint16_t port() const;

  // Bytes read so far from clients (bytes_up, client -> target) and from targets
  // (bytes_down), over all connections. Thread-safe.
  uint64_t bytes_up() const;
  uint64_t bytes_down() const;
  // Connections accepted so far.
  uint64_t connections() const;

  // Closes the listening socket and every connection (data still waiting is dropped), and
  // joins the proxy's thread. Idempotent.
  void stop();

 private:
  struct Impl;
  explicit TcpProxy(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace xmap::net
