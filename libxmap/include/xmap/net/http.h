// The market's small HTTP/1.1 + JSON protocol: a Server that robots expose and a Client that
// other robots call, both over cpp-httplib. Git data does not travel here (it moves over real
// git transports); this carries samples, tender offers, catalogues, advisories,
// advertisements and receipts.
//
// Everything that arrives is untrusted: request and response sizes are bounded before they are
// read, every socket wait has a timeout, and both ends count the bytes they put on and take
// off the wire exactly, so that a robot can budget its traffic and the fleet can bill it.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>

#include "xmap/net/json.h"
#include "xmap/status.h"

namespace xmap::net {

// Where a server's refusals go (one line each, no trailing newline). The library never prints.
// The server calls it from its worker threads, one call at a time.
using Logger = std::function<void(std::string_view)>;

struct Limits {
  // Server: the most a request may carry, request line + headers + body. Each handler also has
  // its own body limit (Server::handle); the smaller wins.
  size_t max_request_bytes = 1 << 20;
  // Client: the most a reply body may carry (after any content decoding). The reply's status
  // line and headers may add at most 64 KiB, in lines of at most 8 KiB.
  size_t max_response_bytes = 4 << 20;
  // Client: establishing the TCP connection.
  std::chrono::milliseconds connect_timeout{2000};
  // Both: the longest wait for the next byte from the peer (and, on the server, for a
  // connection's first or next request), and for room to write the next byte. A message's
  // start line and headers, once their first byte is in, must also be complete within one
  // read_timeout, however steadily they trickle.
  std::chrono::milliseconds read_timeout{5000}, write_timeout{5000};
  // Server: worker threads, so at most this many connections are served at once; further
  // connections wait, accepted, until a worker is free. At least 1.
  size_t threads = 4;
};

// A request as a handler sees it. The body has been read whole and checked against the
// handler's limit.
struct Request {
  std::string method, path, body, content_type;
  std::string peer;  // "127.0.0.1:51234" ("[::1]:51234" for IPv6)
};

// A handler's answer. A status outside 200..299 still counts as a refusal in the counters.
struct Reply {
  int status = 200;
  std::string body, content_type = "application/json";
};

using Handler = std::function<Result<Reply>(const Request&)>;

// An HTTP/1.1 server on its own threads.
//
// Routing is by exact method and path (no patterns, no query strings: "/offers?x=1" is a path
// no handler has). What clients get:
//   - a handler's Reply as it is;
//   - a handler's error as {"error": "<message>"} with invalid -> 400, not_found -> 404,
//     conflict -> 409, any other code -> 500; a handler that throws -> 500 {"error":
//     "internal error"} (the exception's text goes to the log, not to the peer);
//   - a body over the handler's max_body (or over Limits::max_request_bytes with the request
//     line and headers) -> 413, decided from Content-Length before the body is read, without
//     calling the handler; chunked request bodies -> 411 (Content-Length is required);
//   - an unknown method or path -> 404;
//   - bytes that are not HTTP -> 400 or nothing, and the connection is closed.
// Every refusal (status >= 400) is logged with the peer's address. After a refusal that left
// the body unread the connection is closed (after draining the peer's bytes for a moment, so
// that it reads the reply instead of a reset).
class Server {
 public:
  struct Counters {
    uint64_t requests = 0;  // requests answered or attempted (malformed ones too)
    uint64_t refused = 0;   // of which the reply's status was >= 400, or none was sent
    // Bytes taken off the socket for these requests: request line, headers and body as they
    // were on the wire, plus whatever the peer sent after a refused request that was drained
    // before the connection closed. Measured in the socket stream under httplib, not rebuilt
    // from the parsed request, so they equal the client's bytes sent.
    uint64_t bytes_in = 0;
    uint64_t bytes_out = 0;  // status line, headers and body, as written to the socket
    double cpu_seconds = 0;  // the handlers' thread CPU time (CLOCK_THREAD_CPUTIME_ID)
  };

  // Binds `host`:`port` (port 0: any free port; see port()) and listens. Code::io naming
  // host:port when the address cannot be bound. Nothing is served until start().
  static Result<std::unique_ptr<Server>> listen(const std::string& host, uint16_t port, Limits limits, Logger logger);
  ~Server();  // stop()s
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  uint16_t port() const;

  // Registers `handler` for requests `method` `path` whose bodies are at most `max_body` bytes.
  // Register before start(): later registrations are ignored (and logged), and so is a
  // second handler for the same method and path. The handler runs on a worker thread,
  // possibly on several at once, so it must be thread-safe.
  void handle(std::string method, std::string path, size_t max_body, Handler handler);

  // Starts the accept loop on its own thread and returns once it is accepting. Code::conflict
  // when already started or stopped.
  Status start();

  // Stops accepting, lets requests being handled finish (a connection waiting for a request
  // or for a slow body is dropped within ~50 ms), and joins every thread. Idempotent; may be
  // called without start(); must not be called from a handler.
  void stop();

  // Per registered path (methods of one path share an entry), plus "*" for requests that
  // matched no handler or were not HTTP. Thread-safe; a snapshot. A request is counted once
  // its reply has been written, so a client may hold the reply a moment before it shows here.
  std::map<std::string, Counters> counters() const;

 private:
  struct Impl;
  explicit Server(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// An HTTP/1.1 client for one host:port. One request at a time per Client (calls from several
// threads are serialised); each request uses its own connection ("Connection: close").
//
// Errors:
//   - cannot connect, connection reset, peer closed early, a timeout -> Code::io, naming
//     host:port and what happened ("127.0.0.1:8080: GET /x: timed out after 5000 ms");
//   - a reply body over Limits::max_response_bytes -> Code::invalid "... response over N
//     bytes", decided from its Content-Length before any of it is read, or as a chunked or
//     unannounced body arrives; the connection is dropped there, so no more than the limit is
//     ever buffered. A status line and headers over 64 KiB, or a line of them over 8 KiB ->
//     Code::invalid "... response headers over 65536 bytes" / "... with a line over 8192
//     bytes";
//   - a reply with a status outside 200..299 -> Code::not_found (404), Code::conflict (409) or
//     Code::invalid (any other), with the server's "error" text when the body has one;
//   - a path that is not "/" followed by printable ASCII (at most 8000 bytes; no encoding is
//     applied), a content type with control characters, or a host with spaces ->
//     Code::invalid, and nothing is sent.
class Client {
 public:
  Client(std::string host, uint16_t port, Limits limits = {});
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  Result<Reply> get(const std::string& path);
  // An empty content_type is sent as "application/octet-stream".
  Result<Reply> post(const std::string& path, const std::string& body, const std::string& content_type);

  // Bytes this client wrote to and read from its sockets, over all requests so far, counted
  // at the send() and recv() calls under httplib: the exact request lines, headers and bodies,
  // and the exact replies, including those of failed requests as far as they got.
  uint64_t bytes_sent() const;
  uint64_t bytes_received() const;

  // The exact number of bytes a POST of `body_bytes` bytes to `path` with `content_type`
  // puts on the wire around its body (request line and headers), as this Client sends it to
  // `host`:`port`. Grows by one byte each time body_bytes gains a decimal digit. A GET adds
  // the same less the Content-Type and Content-Length headers and one byte ("GET" vs
  // "POST"): see get_overhead.
  static size_t request_overhead(const std::string& host, uint16_t port, const std::string& path,
                                 const std::string& content_type, size_t body_bytes);
  // The exact bytes of a GET of `path` (it has no body).
  static size_t get_overhead(const std::string& host, uint16_t port, const std::string& path);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace xmap::net
