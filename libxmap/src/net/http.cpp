// Server and Client over cpp-httplib 0.11 (Debian's split build). httplib parses and writes
// HTTP; the sockets are ours. Both sides hand httplib a Stream of our own (WireStream) through
// the two virtual hooks it has for that, Server::process_and_close_socket and
// ClientImpl::process_socket, because httplib's own stream can neither count the bytes it
// moves, nor bound what a peer makes it buffer, nor wait less than a second for an idle
// connection, nor tell a timeout from a reset. Routing happens in httplib's pre-routing hook,
// which sees the request line and headers before the body is read, so a body over its
// handler's limit is refused without reading it.
#include "xmap/net/http.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <httplib.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <mutex>
#include <optional>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

namespace xmap::net {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

// A connection serves at most this many requests; the Client closes after one anyway.
constexpr size_t kMaxRequestsPerConnection = 100;
// Bounds on a message's start line and headers, checked as they are read (httplib itself
// buffers a line or a header block of any length).
constexpr size_t kMaxHeadBytes = 64 << 10;
// Client: httplib matches the status line with std::regex, which recurses per character, so
// reply lines stay short. Server: above httplib's own 8 KiB URI limit, so that it answers 414
// rather than the connection just closing.
constexpr size_t kClientMaxLine = 8 << 10;
constexpr size_t kServerMaxLine = 16 << 10;
// Stop waits poll in slices of this, so a stopping server drops idle connections promptly.
constexpr milliseconds kStopSlice{50};
// After refusing a request whose body it did not read, the server reads and discards what
// the peer still sends, for at most this long and this much, before closing: closing a socket
// with unread data makes the kernel send a reset, which can destroy the reply in flight.
constexpr milliseconds kMaxDrainTime{1000};
constexpr size_t kMaxDrainBytes = 8 << 20;
constexpr const char* kUserAgent = "xmap-net/1";

std::string errno_text(int e) {
  std::string s = std::strerror(e);
  if (!s.empty() && s[0] >= 'A' && s[0] <= 'Z' && (s.size() < 2 || !(s[1] >= 'A' && s[1] <= 'Z'))) {
    s[0] = static_cast<char>(s[0] - 'A' + 'a');
  }
  return s;
}

std::string host_port(const std::string& host, uint16_t port) {
  if (host.find(':') != std::string::npos) return fmt::format("[{}]:{}", host, port);
  return fmt::format("{}:{}", host, port);
}

double thread_cpu_seconds() {
  timespec ts{};
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0) return 0;
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

std::optional<uint64_t> parse_decimal(std::string_view s) {
  uint64_t v = 0;
  if (s.empty()) return std::nullopt;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) return std::nullopt;
  return v;
}

void address_of(int fd, bool remote, std::string& ip, int& port) {
  sockaddr_storage ss{};
  socklen_t len = sizeof(ss);
  auto* sa = reinterpret_cast<sockaddr*>(&ss);
  int rc = remote ? getpeername(fd, sa, &len) : getsockname(fd, sa, &len);
  if (rc != 0) return;
  char host[NI_MAXHOST], serv[NI_MAXSERV];
  if (getnameinfo(sa, len, host, sizeof(host), serv, sizeof(serv), NI_NUMERICHOST | NI_NUMERICSERV) != 0) {
    return;
  }
  ip = host;
  port = std::atoi(serv);
}

enum class Wait { ready, timeout, stopped, error };

// poll() for `events` on `fd` for up to `timeout`, in slices when `stop` may interrupt.
Wait wait_for(int fd, short events, milliseconds timeout, const std::atomic<bool>* stop) {
  auto deadline = Clock::now() + timeout;
  for (;;) {
    if (stop && stop->load()) return Wait::stopped;
    // Rounded up, or the last fraction of a millisecond would spin on poll(0).
    auto left = std::chrono::ceil<milliseconds>(deadline - Clock::now());
    if (left.count() < 0) left = milliseconds(0);
    auto slice = stop ? std::min(left, kStopSlice) : left;
    pollfd p{fd, events, 0};
    int rc = ::poll(&p, 1, static_cast<int>(slice.count()));
    if (rc < 0) {
      if (errno == EINTR) continue;
      return Wait::error;
    }
    // Errors and hang-ups are "ready": the following recv()/send() reports them.
    if (rc > 0) return Wait::ready;
    if (Clock::now() >= deadline) return Wait::timeout;
  }
}

// Why a WireStream stopped moving bytes.
enum class Fail { none, timeout, reset, limit, stopped };
// Which bound a Fail::limit hit.
enum class Bound { none, line, head, body };

// The stream httplib reads and writes through. Reads are buffered (httplib reads headers a
// byte at a time); everything received, handed to httplib and written is counted. Reads of a
// message are bounded: its head (up to the blank line) by a size and a line length, the rest
// by a size; past a bound read() fails, as it does on a timeout.
class WireStream final : public httplib::Stream {
 public:
  struct Bounds {
    size_t head_bytes = kMaxHeadBytes, line_bytes = kServerMaxLine;
    uint64_t body_bytes = UINT64_MAX;
  };

  WireStream(int fd, milliseconds read_timeout, milliseconds write_timeout, const std::atomic<bool>* stop)
      : fd_(fd), read_timeout_(read_timeout), write_timeout_(write_timeout), stop_(stop) {}

  // Starts the bounds of a new message (the next request, or the reply).
  void begin_message(Bounds b) {
    bounds_ = b;
    in_head_ = true;
    head_ = line_ = 0;
    body_ = 0;
    last_cr_ = false;
    head_started_ = false;
  }

  bool is_readable() const override {
    return off_ < len_ || wait_for(fd_, POLLIN, read_timeout_, stop_) == Wait::ready;
  }
  bool is_writable() const override { return wait_for(fd_, POLLOUT, write_timeout_, stop_) == Wait::ready; }

  ssize_t read(char* ptr, size_t size) override {
    if (fail_ != Fail::none) return -1;
    if (size == 0) return 0;
    if (off_ == len_) {
      ssize_t n = fill();
      if (n <= 0) return n;
    }
    size_t m = admit(std::min(size, len_ - off_));
    if (m == 0) return -1;
    std::memcpy(ptr, buf_.data() + off_, m);
    off_ += m;
    consumed_ += m;
    return static_cast<ssize_t>(m);
  }

  ssize_t write(const char* ptr, size_t size) override {
    if (fail_ != Fail::none) return -1;
    for (;;) {
      Wait w = wait_for(fd_, POLLOUT, write_timeout_, stop_);
      if (w != Wait::ready) {
        fail(w == Wait::timeout ? Fail::timeout : w == Wait::stopped ? Fail::stopped : Fail::reset, errno, true);
        return -1;
      }
      ssize_t n = ::send(fd_, ptr, size, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n >= 0) {
        written_ += static_cast<uint64_t>(n);
        return n;
      }
      if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK) continue;
      fail(Fail::reset, errno, true);
      return -1;
    }
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override { address_of(fd_, true, ip, port); }
  void get_local_ip_and_port(std::string& ip, int& port) const override { address_of(fd_, false, ip, port); }
  socket_t socket() const override { return fd_; }

  // Reads exactly n bytes into out (for a body whose size was checked); false on failure.
  bool read_exact(std::string& out, size_t n) {
    out.resize(n);
    size_t got = 0;
    while (got < n) {
      ssize_t k = read(out.data() + got, n - got);
      if (k <= 0) {
        if (k == 0) eof_ = true;
        out.resize(got);
        return false;
      }
      got += static_cast<size_t>(k);
    }
    return true;
  }

  uint64_t received() const { return received_; }
  uint64_t consumed() const { return consumed_; }
  uint64_t written() const { return written_; }
  size_t buffered() const { return len_ - off_; }
  size_t head_consumed() const { return head_; }
  bool eof() const { return eof_; }
  Fail failure() const { return fail_; }
  Bound bound_hit() const { return bound_; }
  // What went wrong, for a message: "timed out after 5000 ms", "connection reset by peer".
  std::string failure_text() const {
    switch (fail_) {
      case Fail::timeout:
        return fmt::format("timed out after {} ms{}", (fail_writing_ ? write_timeout_ : read_timeout_).count(),
                           fail_writing_ ? " writing" : "");
      case Fail::reset:
        return errno_ ? errno_text(errno_) : "connection failed";
      case Fail::limit:
        return bound_ == Bound::line   ? "a line over the size limit"
               : bound_ == Bound::head ? "headers over the size limit"
                                       : "over the size limit";
      case Fail::stopped:
        return "stopping";
      case Fail::none:
        break;
    }
    return eof_ ? "connection closed by the peer" : "";
  }

 private:
  ssize_t fill() {
    for (;;) {
      // A head, once begun, must be complete within one read timeout: a peer dripping a
      // byte just inside each timeout would otherwise hold the connection for hours.
      milliseconds timeout = read_timeout_;
      if (in_head_ && head_started_) {
        auto left = std::chrono::duration_cast<milliseconds>(head_start_ + read_timeout_ - Clock::now());
        timeout = std::clamp(left, milliseconds(0), read_timeout_);
      }
      Wait w = wait_for(fd_, POLLIN, timeout, stop_);
      if (w != Wait::ready) {
        fail(w == Wait::timeout ? Fail::timeout : w == Wait::stopped ? Fail::stopped : Fail::reset, errno, false);
        return -1;
      }
      ssize_t n = ::recv(fd_, buf_.data(), buf_.size(), MSG_DONTWAIT);
      if (n > 0) {
        received_ += static_cast<uint64_t>(n);
        off_ = 0;
        len_ = static_cast<size_t>(n);
        return n;
      }
      if (n == 0) {
        eof_ = true;
        return 0;
      }
      if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK) continue;
      fail(Fail::reset, errno, false);
      return -1;
    }
  }

  // How many of the next m buffered bytes the bounds let through.
  size_t admit(size_t m) {
    size_t i = 0;
    const char* p = buf_.data() + off_;
    if (in_head_ && !head_started_ && m > 0) {
      head_started_ = true;
      head_start_ = Clock::now();
    }
    while (i < m && in_head_) {
      if (head_ >= bounds_.head_bytes) return refuse(i, Bound::head);
      char c = p[i];
      if (c == '\n') {
        if (line_ == 0 || (line_ == 1 && last_cr_)) in_head_ = false;
        line_ = 0;
      } else if (line_ + 1 > bounds_.line_bytes) {
        return refuse(i, Bound::line);
      } else {
        ++line_;
      }
      last_cr_ = c == '\r';
      ++head_;
      ++i;
    }
    if (i < m) {
      uint64_t room = bounds_.body_bytes - body_;
      size_t k = static_cast<size_t>(std::min<uint64_t>(m - i, room));
      body_ += k;
      i += k;
      if (i == 0) return refuse(0, Bound::body);
    }
    return i;
  }
  size_t refuse(size_t admitted, Bound b) {
    if (admitted == 0) {
      fail_ = Fail::limit;
      bound_ = b;
    }
    return admitted;
  }
  void fail(Fail f, int e, bool writing) {
    fail_ = f;
    errno_ = f == Fail::reset ? e : 0;
    fail_writing_ = writing;
  }

  int fd_;
  milliseconds read_timeout_, write_timeout_;
  const std::atomic<bool>* stop_;
  std::vector<char> buf_ = std::vector<char>(16 << 10);
  size_t off_ = 0, len_ = 0;
  uint64_t received_ = 0, consumed_ = 0, written_ = 0;
  Bounds bounds_;
  bool in_head_ = true, last_cr_ = false;
  bool head_started_ = false;
  Clock::time_point head_start_;
  size_t head_ = 0, line_ = 0;
  uint64_t body_ = 0;
  bool eof_ = false;
  Fail fail_ = Fail::none;
  Bound bound_ = Bound::none;
  int errno_ = 0;
  bool fail_writing_ = false;
};

int status_for(Code c) {
  switch (c) {
    case Code::invalid:
      return 400;
    case Code::not_found:
      return 404;
    case Code::conflict:
      return 409;
    default:
      return 500;
  }
}

std::string error_body(std::string_view message) {
  nlohmann::json j = {{"error", std::string(message)}};
  return dump_json(j);
}

// The request being served on this thread. httplib calls the pre-routing hook on the thread
// that runs process_and_close_socket, with no way to pass our connection through, so the
// connection is parked here for the duration of process_request().
struct Connection {
  WireStream* stream = nullptr;
  std::string peer;
  // Set by the hook for the current request.
  bool reached = false;     // the hook saw it (it was well-formed HTTP)
  bool refused = false;     // its status was >= 400
  bool must_close = false;  // its body was left unread
  std::string key;          // its counters entry
  double cpu = 0;
  void next_request() {
    reached = refused = must_close = false;
    key.clear();
    cpu = 0;
  }
};
thread_local Connection* tls_connection = nullptr;

}  // namespace

// ---------------------------------------------------------------------------------------------
// Server

struct Server::Impl {
  struct Route {
    size_t max_body;
    Handler handler;
  };

  class Http final : public httplib::Server {
   public:
    explicit Http(Impl& owner) : owner_(owner) {}
    std::atomic<socket_t>& listening_socket() { return svr_sock_; }
    // One request: httplib reads it from `s`, routes it (to Impl::route) and writes the reply.
    bool serve_one(httplib::Stream& s, bool last, bool& closed) { return process_request(s, last, closed, nullptr); }

   private:
    bool process_and_close_socket(socket_t sock) override { return owner_.serve(sock); }
    Impl& owner_;
  };

  // httplib::Server's constructor sets SIGPIPE to SIG_IGN for the whole process; a library
  // must not change that behind its caller's back, and every send() of ours passes
  // MSG_NOSIGNAL anyway, so the caller's disposition is put back.
  struct SigpipeSaver {
    struct sigaction saved {};
    bool have = false;
    SigpipeSaver() { have = sigaction(SIGPIPE, nullptr, &saved) == 0; }
    void restore() {
      if (have) sigaction(SIGPIPE, &saved, nullptr);
    }
  };

  Impl(Limits l, Logger lg) : limits(l), logger(std::move(lg)), http(*this) {
    sigpipe.restore();
    limits.threads = std::max<size_t>(limits.threads, 1);
  }

  Limits limits;
  Logger logger;
  SigpipeSaver sigpipe;  // before http, so that it sees the disposition httplib changes
  Http http;
  uint16_t port = 0;

  std::map<std::pair<std::string, std::string>, Route> routes;  // read-only once started

  mutable std::mutex counters_mu;
  std::map<std::string, Counters> counters;

  std::mutex log_mu;
  std::mutex lifecycle_mu;
  std::atomic<bool> started{false}, stopped{false}, stopping{false}, loop_done{false};
  std::thread thread;

  template <typename... Args>
  void log(fmt::format_string<Args...> f, Args&&... args) {
    if (!logger) return;
    std::string line = fmt::format(f, std::forward<Args>(args)...);
    std::lock_guard<std::mutex> lock(log_mu);
    try {
      logger(line);
    } catch (...) {
      // A logger that throws must not take a worker thread, or the reply, with it.
    }
  }

  void account(const std::string& key, uint64_t in, uint64_t out, bool request, bool refused, double cpu) {
    std::lock_guard<std::mutex> lock(counters_mu);
    Counters& c = counters[key];
    if (request) ++c.requests;
    if (refused) ++c.refused;
    c.bytes_in += in;
    c.bytes_out += out;
    c.cpu_seconds += cpu;
  }

  // Serves one accepted connection: requests one after another until the peer closes, a
  // timeout, a refusal that left bytes unread, or stop().
  bool serve(socket_t sock) {
    int one = 1;
    setsockopt(sock, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
    WireStream stream(sock, limits.read_timeout, limits.write_timeout, &stopping);
    Connection conn;
    conn.stream = &stream;
    {
      std::string ip;
      int p = -1;
      stream.get_remote_ip_and_port(ip, p);
      conn.peer = host_port(ip, static_cast<uint16_t>(p < 0 ? 0 : p));
    }
    tls_connection = &conn;
    std::string last_key;
    bool drain = false;
    for (size_t n = 0; n < kMaxRequestsPerConnection && !stopping; ++n) {
      if (!stream.is_readable()) break;  // idle for read_timeout, or stopping
      conn.next_request();
      WireStream::Bounds b;
      b.head_bytes = std::min(kMaxHeadBytes, limits.max_request_bytes);
      b.line_bytes = kServerMaxLine;
      b.body_bytes = limits.max_request_bytes;
      stream.begin_message(b);
      uint64_t in0 = stream.consumed(), out0 = stream.written();
      bool closed = false;
      bool ok = false;
      try {
        ok = http.serve_one(stream, n + 1 == kMaxRequestsPerConnection, closed);
      } catch (const std::exception& e) {
        // httplib catches only what routing throws; anything else would end the process
        // from a worker thread.
        log("connection from {} failed: {}", conn.peer, printable(e.what()));
      }
      uint64_t in = stream.consumed() - in0, out = stream.written() - out0;
      if (in == 0 && out == 0) break;  // the peer closed (or went quiet) between requests
      std::string key = conn.reached ? conn.key : "*";
      if (!conn.reached) {
        std::string why = stream.failure_text();
        log("refused {} bytes that are not a well-formed HTTP request from {}{}{}", in, conn.peer,
            why.empty() ? "" : ": ", why);
      }
      account(key, in, out, true, !conn.reached || conn.refused, conn.cpu);
      last_key = key;
      if (!ok || closed || conn.must_close || !conn.reached) {
        drain = conn.must_close || !conn.reached;
        break;
      }
    }
    uint64_t residual = stream.buffered();
    if (drain && stream.failure() == Fail::none && !stream.eof()) residual += drain_socket(sock);
    if (residual > 0) account(last_key.empty() ? "*" : last_key, residual, 0, false, false, 0);
    tls_connection = nullptr;
    ::shutdown(sock, SHUT_RDWR);
    ::close(sock);
    return true;
  }

  uint64_t drain_socket(int sock) {
    ::shutdown(sock, SHUT_WR);
    auto deadline = Clock::now() + std::min(limits.read_timeout, kMaxDrainTime);
    std::vector<char> junk(16 << 10);
    uint64_t total = 0;
    while (total < kMaxDrainBytes && !stopping) {
      auto left = std::chrono::duration_cast<milliseconds>(deadline - Clock::now());
      if (left.count() <= 0) break;
      if (wait_for(sock, POLLIN, left, &stopping) != Wait::ready) break;
      ssize_t n = ::recv(sock, junk.data(), junk.size(), MSG_DONTWAIT);
      if (n < 0 && (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK)) continue;
      if (n <= 0) break;
      total += static_cast<uint64_t>(n);
    }
    return total;
  }

  // Sets a refusal as the reply and logs it.
  void refuse(Connection& c, const httplib::Request& req, httplib::Response& res, int status,
              const std::string& message) {
    c.refused = true;
    res.status = status;
    res.set_content(error_body(message), "application/json");
    if (c.must_close) res.set_header("Connection", "close");
    log("refused {} {} from {}: {} {}", printable(req.method, 16), printable(req.target), c.peer, status,
        printable(message, 300));
  }

  // httplib's pre-routing hook: every well-formed request comes here with its line and
  // headers read and its body not.
  httplib::Server::HandlerResponse route(const httplib::Request& req, httplib::Response& res) {
    Connection* c = tls_connection;
    if (!c) return httplib::Server::HandlerResponse::Unhandled;
    c->reached = true;
    try {
      return route_to_handler(c, req, res);
    } catch (const std::exception& e) {
      // Ours, not the handler's (those are caught below): out of memory for a body, say.
      log("request {} {} from {} failed: {}", printable(req.method, 16), printable(req.target), c->peer,
          printable(e.what()));
      c->must_close = true;
      refuse(*c, req, res, 500, "internal error");
      return httplib::Server::HandlerResponse::Handled;
    }
  }

  httplib::Server::HandlerResponse route_to_handler(Connection* c, const httplib::Request& req,
                                                    httplib::Response& res) {
    // Content-Length is what a body would need; without it (and without chunking) there is
    // none. A body is read only below, so every early refusal leaves it unread.
    size_t lengths = req.get_header_value_count("Content-Length");
    bool chunked = req.has_header("Transfer-Encoding");
    std::optional<uint64_t> length =
        lengths == 1 ? parse_decimal(req.get_header_value("Content-Length")) : std::optional<uint64_t>(0);
    c->must_close = chunked || lengths > 1 || !length || *length > 0;

    auto it = routes.find({req.method, req.target});
    if (it == routes.end()) {
      c->key = "*";
      refuse(*c, req, res, 404, fmt::format("no handler for {} {}", printable(req.method, 16), printable(req.target)));
      return httplib::Server::HandlerResponse::Handled;
    }
    c->key = req.target;
    const Route& r = it->second;
    if (chunked) {
      refuse(*c, req, res, 411, "chunked request bodies are not accepted: send Content-Length");
      return httplib::Server::HandlerResponse::Handled;
    }
    if (lengths > 1 || !length) {
      refuse(*c, req, res, 400, "malformed Content-Length");
      return httplib::Server::HandlerResponse::Handled;
    }
    size_t head = c->stream->head_consumed();
    uint64_t room = limits.max_request_bytes > head ? limits.max_request_bytes - head : 0;
    uint64_t limit = std::min<uint64_t>(r.max_body, room);
    if (*length > limit) {
      refuse(*c, req, res, 413, fmt::format("body of {} bytes over the limit of {} bytes", *length, limit));
      return httplib::Server::HandlerResponse::Handled;
    }
    Request in;
    if (!c->stream->read_exact(in.body, static_cast<size_t>(*length))) {
      std::string why = c->stream->failure_text();
      refuse(*c, req, res, 400,
             fmt::format("body ended after {} of {} bytes{}{}", in.body.size(), *length, why.empty() ? "" : ": ", why));
      return httplib::Server::HandlerResponse::Handled;
    }
    c->must_close = false;
    in.method = req.method;
    in.path = req.target;
    in.content_type = req.get_header_value("Content-Type");
    in.peer = c->peer;

    std::optional<Result<Reply>> out;
    double cpu0 = thread_cpu_seconds();
    try {
      out.emplace(r.handler(in));
    } catch (const std::exception& e) {
      log("handler for {} {} threw: {}", in.method, printable(in.path), printable(e.what(), 300));
    } catch (...) {
      log("handler for {} {} threw a non-exception", in.method, printable(in.path));
    }
    c->cpu = thread_cpu_seconds() - cpu0;
    if (!out) {
      refuse(*c, req, res, 500, "internal error");
    } else if (!out->ok()) {
      refuse(*c, req, res, status_for(out->status().code()), out->status().message());
    } else if (out->value().status < 200 || out->value().status > 599) {
      refuse(*c, req, res, 500, fmt::format("handler returned status {}", out->value().status));
    } else {
      Reply& rep = out->value();
      res.status = rep.status;
      res.set_content(rep.body, rep.content_type);
      if (rep.status >= 400) {
        c->refused = true;
        log("refused {} {} from {}: {}", in.method, printable(in.path), c->peer, rep.status);
      }
    }
    return httplib::Server::HandlerResponse::Handled;
  }
};

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Server::~Server() { stop(); }

Result<std::unique_ptr<Server>> Server::listen(const std::string& host, uint16_t port, Limits limits, Logger logger) {
  auto impl = std::make_unique<Impl>(limits, std::move(logger));
  Impl* raw = impl.get();
  size_t threads = impl->limits.threads;
  impl->http.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  // httplib's default also sets SO_REUSEPORT, with which a second server on a port in use
  // binds it too and silently takes half its connections.
  impl->http.set_socket_options([](socket_t sock) {
    int one = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  });
  impl->http.set_pre_routing_handler(
      [raw](const httplib::Request& req, httplib::Response& res) { return raw->route(req, res); });
  // Only for the Keep-Alive header httplib writes; the waits themselves are ours.
  impl->http.set_keep_alive_max_count(kMaxRequestsPerConnection);
  impl->http.set_keep_alive_timeout(std::max<time_t>(1, (limits.read_timeout.count() + 999) / 1000));
  errno = 0;
  int bound = port == 0 ? impl->http.bind_to_any_port(host) : (impl->http.bind_to_port(host, port) ? port : -1);
  if (bound <= 0) {
    int e = errno;
    return Error(Code::io, "cannot listen on {}: {}", host_port(host, port), e ? errno_text(e) : "cannot bind");
  }
  impl->port = static_cast<uint16_t>(bound);
  return std::unique_ptr<Server>(new Server(std::move(impl)));
}

uint16_t Server::port() const { return impl_->port; }

void Server::handle(std::string method, std::string path, size_t max_body, Handler handler) {
  if (impl_->started) {
    impl_->log("handler for {} {} registered after start: ignored", method, path);
    return;
  }
  auto key = std::make_pair(std::move(method), std::move(path));
  if (impl_->routes.count(key)) {
    impl_->log("second handler for {} {}: ignored", key.first, key.second);
    return;
  }
  impl_->routes.emplace(std::move(key), Impl::Route{max_body, std::move(handler)});
}

Status Server::start() {
  std::lock_guard<std::mutex> lock(impl_->lifecycle_mu);
  if (impl_->started || impl_->stopped) {
    return Error(Code::conflict, "server on port {} already {}", impl_->port, impl_->stopped ? "stopped" : "started");
  }
  impl_->started = true;
  Impl* raw = impl_.get();
  try {
    impl_->thread = std::thread([raw] {
      raw->http.listen_after_bind();
      raw->loop_done = true;
    });
  } catch (const std::system_error& e) {
    impl_->loop_done = true;
    return Error(Code::io, "server on port {}: cannot start a thread: {}", impl_->port, e.what());
  }
  // httplib's stop() does nothing until its loop runs, so start() waits for it.
  while (!impl_->http.is_running() && !impl_->loop_done) std::this_thread::sleep_for(milliseconds(1));
  if (impl_->loop_done) return Error(Code::io, "server on port {} stopped at once", impl_->port);
  return Status::Ok();
}

void Server::stop() {
  std::lock_guard<std::mutex> lock(impl_->lifecycle_mu);
  if (impl_->stopped) return;
  impl_->stopped = true;
  impl_->stopping = true;
  if (impl_->thread.joinable()) {
    impl_->http.stop();
    impl_->thread.join();
  } else {
    socket_t s = impl_->http.listening_socket().exchange(INVALID_SOCKET);
    if (s != INVALID_SOCKET) ::close(s);
  }
}

std::map<std::string, Server::Counters> Server::counters() const {
  std::lock_guard<std::mutex> lock(impl_->counters_mu);
  return impl_->counters;
}

// ---------------------------------------------------------------------------------------------
// Client

namespace {

using HeaderList = std::vector<std::pair<std::string, std::string>>;

// Every header this client sends, set explicitly so that httplib adds none of its own and the
// bytes on the wire are a function of these arguments alone.
HeaderList request_headers(const std::string& host, uint16_t port, bool post, const std::string& content_type,
                           size_t body_bytes) {
  HeaderList h = {
      {"Accept", "*/*"}, {"Connection", "close"}, {"Host", host_port(host, port)}, {"User-Agent", kUserAgent}};
  if (post) {
    h.emplace_back("Content-Length", std::to_string(body_bytes));
    h.emplace_back("Content-Type", content_type.empty() ? "application/octet-stream" : content_type);
  }
  return h;
}

size_t head_size(const std::string& method, const std::string& path, const HeaderList& headers) {
  size_t n = method.size() + 1 + path.size() + std::strlen(" HTTP/1.1\r\n");
  for (const auto& [k, v] : headers) n += k.size() + 2 + v.size() + 2;
  return n + 2;
}

bool valid_path(const std::string& path) {
  if (path.empty() || path[0] != '/' || path.size() > 8000) return false;
  return std::all_of(path.begin(), path.end(), [](char c) { return c > 0x20 && c < 0x7f; });
}

bool valid_header_value(const std::string& v) {
  return std::all_of(v.begin(), v.end(), [](char c) {
    auto u = static_cast<unsigned char>(c);
    return u >= 0x20 && u != 0x7f;
  });
}

}  // namespace

struct Client::Impl {
  class Http final : public httplib::ClientImpl {
   public:
    Http(Client::Impl& owner, const std::string& host, int port) : httplib::ClientImpl(host, port), owner_(owner) {}

   protected:
    // Our own connect, for a millisecond timeout and the errno of a failure.
    bool create_and_connect_socket(Socket& socket, httplib::Error& error) override {
      error = owner_.connect(socket.sock);
      return error == httplib::Error::Success;
    }

   private:
    bool process_socket(const Socket& socket, std::function<bool(httplib::Stream&)> callback) override {
      WireStream s(socket.sock, owner_.limits.read_timeout, owner_.limits.write_timeout, nullptr);
      WireStream::Bounds b;
      b.head_bytes = kMaxHeadBytes;
      b.line_bytes = kClientMaxLine;
      b.body_bytes = 2 * static_cast<uint64_t>(owner_.limits.max_response_bytes) + kMaxHeadBytes;
      s.begin_message(b);
      bool ok = callback(s);
      owner_.sent += s.written();
      owner_.received += s.received();
      owner_.last_failure = s.failure();
      owner_.last_failure_text = s.failure_text();
      owner_.last_eof = s.eof();
      owner_.last_bound = s.bound_hit();
      return ok;
    }
    bool is_ssl() const override { return false; }

    Client::Impl& owner_;
  };

  Impl(std::string h, uint16_t p, Limits l) : host(std::move(h)), port(p), limits(l), http(*this, host, p) {
    http.set_url_encode(false);  // paths are checked to need no encoding, so they go as given
    http.set_keep_alive(false);
    http.set_follow_location(false);
  }

  std::string host;
  uint16_t port;
  Limits limits;
  Http http;
  std::atomic<uint64_t> sent{0}, received{0};
  // Of the last request (requests are serialised by httplib's request mutex and ours).
  std::mutex request_mu;
  std::string connect_error;
  Fail last_failure = Fail::none;
  std::string last_failure_text;
  bool last_eof = false;
  Bound last_bound = Bound::none;

  httplib::Error connect(socket_t& out) {
    connect_error.clear();
    addrinfo hints{};
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_NUMERICSERV;
    addrinfo* res = nullptr;
    std::string service = std::to_string(port);
    int gai = getaddrinfo(host.c_str(), service.c_str(), &hints, &res);
    if (gai != 0) {
      connect_error = fmt::format("cannot resolve host: {}", gai_strerror(gai));
      return httplib::Error::Connection;
    }
    auto deadline = Clock::now() + limits.connect_timeout;
    httplib::Error result = httplib::Error::Connection;
    for (addrinfo* ai = res; ai; ai = ai->ai_next) {
      int fd = ::socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, ai->ai_protocol);
      if (fd < 0) {
        connect_error = errno_text(errno);
        continue;
      }
      int rc = ::connect(fd, ai->ai_addr, ai->ai_addrlen);
      int err = rc == 0 ? 0 : errno;
      if (err == EINPROGRESS) {
        auto left = std::chrono::duration_cast<milliseconds>(deadline - Clock::now());
        Wait w = wait_for(fd, POLLOUT, std::max(left, milliseconds(0)), nullptr);
        if (w == Wait::timeout) {
          ::close(fd);
          connect_error = fmt::format("timed out after {} ms", limits.connect_timeout.count());
          result = httplib::Error::ConnectionTimeout;
          break;
        }
        socklen_t len = sizeof(err);
        if (w != Wait::ready || getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) != 0) err = errno ? errno : EIO;
      }
      if (err != 0) {
        ::close(fd);
        connect_error = errno_text(err);
        continue;
      }
      int one = 1;
      setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
      out = fd;
      result = httplib::Error::Success;
      break;
    }
    freeaddrinfo(res);
    return result;
  }

  Result<Reply> request(const std::string& method, const std::string& path, const std::string* body,
                        const std::string& content_type) {
    std::lock_guard<std::mutex> lock(request_mu);
    std::string where = fmt::format("{}: {} {}", host_port(host, port), method, printable(path));
    try {
      return request_unlocked(where, method, path, body, content_type);
    } catch (const std::exception& e) {
      return Error(Code::io, "{}: {}", where, printable(e.what()));
    }
  }

  Result<Reply> request_unlocked(const std::string& where, const std::string& method, const std::string& path,
                                 const std::string* body, const std::string& content_type) {
    if (host.empty() || !valid_header_value(host) || host.find(' ') != std::string::npos) {
      return Error(Code::invalid, "{}: not a host name", where);
    }
    if (!valid_path(path)) {
      return Error(Code::invalid, "{}: a path must be '/' followed by printable ASCII, at most 8000 bytes", where);
    }
    if (!valid_header_value(content_type)) {
      return Error(Code::invalid, "{}: control characters in the content type", where);
    }
    bool post = body != nullptr;
    httplib::Request req;
    req.method = method;
    req.path = path;
    for (auto& [k, v] : request_headers(host, port, post, content_type, post ? body->size() : 0)) {
      // httplib adds "Content-Length: 0" to every empty POST, even one that has it already.
      if (post && body->empty() && k == "Content-Length") continue;
      req.headers.emplace(k, v);
    }
    if (post) req.body = *body;

    const size_t max = limits.max_response_bytes;
    bool over = false;
    std::string reply_body;
    req.response_handler = [&](const httplib::Response& r) {
      if (r.has_header("Content-Length")) {
        auto n = parse_decimal(r.get_header_value("Content-Length"));
        if (n && *n > max) {
          over = true;
          return false;
        }
        if (n) reply_body.reserve(static_cast<size_t>(*n));
      }
      return true;
    };
    req.content_receiver = [&](const char* data, size_t n, uint64_t, uint64_t) {
      if (reply_body.size() + n > max) {
        over = true;
        return false;
      }
      reply_body.append(data, n);
      return true;
    };

    httplib::Response res;
    httplib::Error err = httplib::Error::Success;
    last_failure = Fail::none;
    last_failure_text.clear();
    last_eof = false;
    bool ok = http.send(req, res, err);
    if (!over && !ok && last_failure == Fail::limit) {
      if (last_bound == Bound::line) {
        return Error(Code::invalid, "{}: response with a line over {} bytes", where, kClientMaxLine);
      }
      if (last_bound == Bound::head) {
        return Error(Code::invalid, "{}: response headers over {} bytes", where, kMaxHeadBytes);
      }
      over = true;
    }
    if (over) return Error(Code::invalid, "{}: response over {} bytes", where, max);
    if (!ok) {
      switch (err) {
        case httplib::Error::Connection:
        case httplib::Error::ConnectionTimeout:
          return Error(Code::io, "{}: cannot connect: {}", where, connect_error.empty() ? "failed" : connect_error);
        default:
          break;
      }
      if (last_failure != Fail::none) return Error(Code::io, "{}: {}", where, last_failure_text);
      if (last_eof) return Error(Code::io, "{}: connection closed before the reply was complete", where);
      return Error(Code::invalid, "{}: malformed reply ({})", where, httplib::to_string(err));
    }
    if (res.status >= 200 && res.status <= 299) {
      Reply r;
      r.status = res.status;
      r.body = std::move(reply_body);
      r.content_type = res.get_header_value("Content-Type");
      return r;
    }
    std::string text;
    if (auto j = parse_json(reply_body); j.ok() && j->is_object()) {
      if (auto e = get_string(*j, "error", 1000); e.ok()) text = printable(*e, 1000);
    }
    if (text.empty()) text = fmt::format("HTTP {} {}", res.status, printable(res.reason, 100));
    Code code = res.status == 404 ? Code::not_found : res.status == 409 ? Code::conflict : Code::invalid;
    return Error(code, "{}: {}", where, text);
  }
};

Client::Client(std::string host, uint16_t port, Limits limits)
    : impl_(std::make_unique<Impl>(std::move(host), port, limits)) {}

Client::~Client() = default;

Result<Reply> Client::get(const std::string& path) { return impl_->request("GET", path, nullptr, ""); }

Result<Reply> Client::post(const std::string& path, const std::string& body, const std::string& content_type) {
  return impl_->request("POST", path, &body, content_type);
}

uint64_t Client::bytes_sent() const { return impl_->sent; }
uint64_t Client::bytes_received() const { return impl_->received; }

size_t Client::request_overhead(const std::string& host, uint16_t port, const std::string& path,
                                const std::string& content_type, size_t body_bytes) {
  return head_size("POST", path, request_headers(host, port, true, content_type, body_bytes));
}

size_t Client::get_overhead(const std::string& host, uint16_t port, const std::string& path) {
  return head_size("GET", path, request_headers(host, port, false, "", 0));
}

}  // namespace xmap::net
