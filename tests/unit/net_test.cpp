// The network layer against real sockets: our Server and Client, hostile peers played by raw
// sockets, the proxy measuring the wire, and a real git daemon through the proxy.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <mutex>
#include <new>
#include <string>
#include <thread>
#include <vector>

#include "xmap/net/http.h"
#include "xmap/net/proxy.h"

extern char** environ;

// The largest single allocation while tracking is on, to show that a reply announcing 10 MB
// is refused without a buffer for it.
namespace {
std::atomic<bool> g_track_alloc{false};
std::atomic<size_t> g_peak_alloc{0};
}  // namespace

// Out of line: inlined into callers, GCC pairs the free() here with operator new and warns
// (-Wmismatched-new-delete), though replacing both is exactly what the standard allows.
__attribute__((noinline)) void* operator new(std::size_t n) {
  if (g_track_alloc.load(std::memory_order_relaxed)) {
    size_t p = g_peak_alloc.load();
    while (n > p && !g_peak_alloc.compare_exchange_weak(p, n)) {
    }
  }
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) void* operator new[](std::size_t n) { return operator new(n); }
__attribute__((noinline)) void operator delete(void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete[](void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void* p, std::size_t) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace xmap::net {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;
using json = nlohmann::json;

int64_t ms_since(Clock::time_point t) { return std::chrono::duration_cast<milliseconds>(Clock::now() - t).count(); }

bool wait_until(const std::function<bool()>& pred, milliseconds timeout = milliseconds(3000)) {
  auto end = Clock::now() + timeout;
  while (Clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(milliseconds(5));
  }
  return pred();
}

uint64_t splitmix64(uint64_t& s) {
  uint64_t z = (s += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

std::string random_bytes(uint64_t seed, size_t n) {
  std::string s(n, '\0');
  for (auto& c : s) c = static_cast<char>(splitmix64(seed) & 0xff);
  return s;
}

struct LogSink {
  std::mutex mu;
  std::vector<std::string> lines;
  Logger logger() {
    return [this](std::string_view l) {
      std::lock_guard<std::mutex> lock(mu);
      lines.emplace_back(l);
    };
  }
  bool contains(const std::string& a, const std::string& b = "") {
    std::lock_guard<std::mutex> lock(mu);
    for (const auto& l : lines) {
      if (l.find(a) != std::string::npos && l.find(b) != std::string::npos) return true;
    }
    return false;
  }
  std::string all() {
    std::lock_guard<std::mutex> lock(mu);
    std::string s;
    for (const auto& l : lines) s += l + "\n";
    return s;
  }
};

// ----- raw sockets, for peers that misbehave -----

int listen_raw(uint16_t& port, int backlog = 16) {
  int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0 || ::listen(fd, backlog) != 0) {
    ADD_FAILURE() << "cannot listen: " << std::strerror(errno);
    return -1;
  }
  socklen_t len = sizeof(a);
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  port = ntohs(a.sin_port);
  return fd;
}

int connect_raw(uint16_t port) {
  int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool send_all(int fd, std::string_view s) {
  while (!s.empty()) {
    ssize_t n = ::send(fd, s.data(), s.size(), MSG_NOSIGNAL);
    if (n <= 0) return false;
    s.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

// Reads until EOF, error or timeout; `eof` says whether the peer closed.
std::string read_all(int fd, milliseconds timeout, bool* eof = nullptr) {
  std::string out;
  auto end = Clock::now() + timeout;
  if (eof) *eof = false;
  for (;;) {
    auto left = std::chrono::duration_cast<milliseconds>(end - Clock::now()).count();
    if (left <= 0) return out;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left)) <= 0) return out;
    char buf[65536];
    ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n <= 0) {
      if (eof) *eof = true;
      return out;
    }
    out.append(buf, static_cast<size_t>(n));
  }
}

// Reads an HTTP request head (up to the blank line) from a raw socket.
std::string read_head(int fd) {
  std::string s;
  char c;
  while (s.find("\r\n\r\n") == std::string::npos && ::recv(fd, &c, 1, 0) == 1) s += c;
  return s;
}

// ----- a server with a few handlers -----

struct Fixture {
  LogSink log;
  std::unique_ptr<Server> server;
  std::atomic<int> small_calls{0};

  explicit Fixture(Limits limits = {}) {
    auto s = Server::listen("127.0.0.1", 0, limits, log.logger());
    EXPECT_TRUE(s.ok()) << s.status().message();
    server = std::move(s).value();
    server->handle("GET", "/ping", 0, [](const Request&) -> Result<Reply> {
      Reply r;
      r.body = R"({"pong":true})";
      return r;
    });
    server->handle("POST", "/echo", 1 << 20, [](const Request& req) -> Result<Reply> {
      XMAP_ASSIGN(json j, parse_json(req.body));
      XMAP_ASSIGN(uint64_t n, get_uint(j, "n", 1000000));
      Reply r;
      r.body = dump_json(json{{"twice", 2 * n}, {"peer", req.peer}, {"type", req.content_type}});
      return r;
    });
    server->handle("POST", "/blob", 1 << 20, [](const Request& req) -> Result<Reply> {
      Reply r;
      r.body = std::to_string(req.body.size());
      r.content_type = "text/plain";
      return r;
    });
    server->handle("POST", "/small", 100, [this](const Request&) -> Result<Reply> {
      ++small_calls;
      return Reply{};
    });
    server->handle("GET", "/invalid", 0,
                   [](const Request&) -> Result<Reply> { return Error(Code::invalid, "price out of range"); });
    server->handle("GET", "/missing", 0,
                   [](const Request&) -> Result<Reply> { return Error(Code::not_found, "no such sample"); });
    server->handle("GET", "/conflict", 0,
                   [](const Request&) -> Result<Reply> { return Error(Code::conflict, "offer already taken"); });
    server->handle("GET", "/broken", 0,
                   [](const Request&) -> Result<Reply> { return Error(Code::corruption, "ledger damaged"); });
    server->handle("GET", "/throws", 0,
                   [](const Request&) -> Result<Reply> { throw std::runtime_error("boom in handler"); });
    server->handle("GET", "/accepted", 0, [](const Request&) -> Result<Reply> {
      Reply r;
      r.status = 202;
      r.body = "{}";
      return r;
    });
    server->handle("GET", "/burn", 0, [](const Request&) -> Result<Reply> {
      // 30 ms of this thread's CPU (not of wall time, which a busy machine stretches), for
      // the cpu_seconds counter.
      timespec t0{}, t{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0);
      volatile uint64_t x = 0;
      do {
        for (int i = 0; i < 10000; ++i) x = x + 1;
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
      } while ((t.tv_sec - t0.tv_sec) * 1000000000L + (t.tv_nsec - t0.tv_nsec) < 30000000L);
      return Reply{};
    });
    EXPECT_TRUE(server->start().ok());
  }
  uint16_t port() const { return server->port(); }
};

// ----- JSON -----

TEST(Json, ParsesAndRefusesGarbage) {
  auto ok = parse_json(R"( {"a": [1, 2, {"b": "c"}]} )");
  ASSERT_TRUE(ok.ok()) << ok.status().message();
  EXPECT_EQ((*ok)["a"][2]["b"], "c");
  for (const char* bad : {"", "{", "{\"a\":}", "[1,]", "nul", "{} {}", "\x01\x02", "\"\xff\xfe\""}) {
    auto r = parse_json(bad);
    EXPECT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), Code::invalid);
    EXPECT_EQ(r.status().message().rfind("invalid JSON: ", 0), 0u) << r.status().message();
    EXPECT_EQ(r.status().message().find("[json.exception"), std::string::npos);
    for (char c : r.status().message()) EXPECT_TRUE(c >= 0x20 && c < 0x7f) << r.status().message();
  }
}

TEST(Json, BoundsNestingDepth) {
  EXPECT_TRUE(parse_json(std::string(16, '[') + std::string(16, ']')).ok());
  auto deep = parse_json(std::string(17, '[') + std::string(17, ']'));
  ASSERT_FALSE(deep.ok());
  EXPECT_NE(deep.status().message().find("nested deeper than 16"), std::string::npos);
  // A million brackets: refused by the scan, without recursion.
  auto huge = parse_json(std::string(1000000, '['));
  ASSERT_FALSE(huge.ok());
  EXPECT_NE(huge.status().message().find("nested deeper"), std::string::npos);
  // Brackets inside strings are not nesting.
  EXPECT_TRUE(parse_json(R"({"s": "[[[[[[[[[[[[[[[[[[[[[[[[\"[[[["})", 2).ok());
  EXPECT_FALSE(parse_json("[[[]]]", 2).ok());
}

TEST(Json, TypedGettersNameTheField) {
  auto j = parse_json(R"({"name": "robot-3", "price": 12.5, "count": 7, "neg": -1, "frac": 3.0,
                          "huge": 1e300, "list": []})");
  ASSERT_TRUE(j.ok()) << j.status().message();
  EXPECT_EQ(*get_string(*j, "name", 16), "robot-3");
  EXPECT_NE(get_string(*j, "name", 3).status().message().find("field 'name' longer than 3"), std::string::npos);
  EXPECT_NE(get_string(*j, "nope", 3).status().message().find("field 'nope' missing"), std::string::npos);
  EXPECT_NE(get_string(*j, "price", 3).status().message().find("field 'price' is not a string"), std::string::npos);
  EXPECT_DOUBLE_EQ(*get_number(*j, "price", 0, 100), 12.5);
  EXPECT_DOUBLE_EQ(*get_number(*j, "count", 0, 100), 7.0);
  EXPECT_NE(get_number(*j, "price", 0, 10).status().message().find("field 'price' out of range"), std::string::npos);
  EXPECT_NE(get_number(*j, "name", 0, 10).status().message().find("field 'name' is not a number"), std::string::npos);
  EXPECT_FALSE(get_number(*j, "huge", 0, 1e299).ok());
  EXPECT_FALSE(get_uint(*j, "huge").ok());
  // Not finite is not JSON.
  EXPECT_FALSE(parse_json(R"({"big": 1e999})").ok());
  EXPECT_FALSE(parse_json(R"({"nan": NaN})").ok());
  EXPECT_EQ(*get_uint(*j, "count", 10), 7u);
  EXPECT_NE(get_uint(*j, "count", 6).status().message().find("field 'count' over 6"), std::string::npos);
  EXPECT_NE(get_uint(*j, "neg").status().message().find("field 'neg' is negative"), std::string::npos);
  EXPECT_NE(get_uint(*j, "frac").status().message().find("field 'frac' is not a non-negative integer"),
            std::string::npos);
  EXPECT_NE(get_uint((*j)["list"], "x").status().message().find("not an object"), std::string::npos);
  EXPECT_EQ(get_uint(*j, "list").status().code(), Code::invalid);
}

TEST(Json, DumpNeverThrowsOnInvalidUtf8) {
  json j = {{"error", std::string("bad \xff byte")}};
  EXPECT_NE(dump_json(j).find("bad"), std::string::npos);
}

// ----- Server and Client -----

TEST(Http, RoundTripJson) {
  Fixture f;
  Client c("127.0.0.1", f.port());
  auto g = c.get("/ping");
  ASSERT_TRUE(g.ok()) << g.status().message();
  EXPECT_EQ(g->status, 200);
  EXPECT_EQ(g->body, R"({"pong":true})");
  EXPECT_EQ(g->content_type, "application/json");

  auto p = c.post("/echo", R"({"n": 21})", "application/json");
  ASSERT_TRUE(p.ok()) << p.status().message();
  auto j = parse_json(p->body);
  ASSERT_TRUE(j.ok()) << p->body;
  EXPECT_EQ((*j)["twice"], 42);
  EXPECT_EQ((*j)["type"], "application/json");
  EXPECT_EQ((*j)["peer"].get<std::string>().rfind("127.0.0.1:", 0), 0u);

  auto accepted = c.get("/accepted");
  ASSERT_TRUE(accepted.ok()) << accepted.status().message();
  EXPECT_EQ(accepted->status, 202);

  // Bad input inside the handler comes back as a 400 with the handler's text.
  auto bad = c.post("/echo", R"({"n": -3})", "application/json");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), Code::invalid);
  EXPECT_NE(bad.status().message().find("field 'n' is negative"), std::string::npos) << bad.status().message();

  ASSERT_TRUE(c.get("/burn").ok());

  // The server's counters agree with the client's, byte for byte.
  ASSERT_TRUE(wait_until([&] {
    auto k = f.server->counters();
    return k["/ping"].requests == 1 && k["/echo"].requests == 2 && k["/burn"].requests == 1 &&
           k["/accepted"].requests == 1;
  }));
  auto k = f.server->counters();
  EXPECT_EQ(k["/echo"].refused, 1u);
  EXPECT_EQ(k["/ping"].refused, 0u);
  uint64_t in = 0, out = 0;
  for (auto& [path, v] : k) {
    in += v.bytes_in;
    out += v.bytes_out;
  }
  EXPECT_EQ(in, c.bytes_sent());
  EXPECT_EQ(out, c.bytes_received());
  EXPECT_GE(k["/burn"].cpu_seconds, 0.030);
  EXPECT_LT(k["/burn"].cpu_seconds, 0.060);
  EXPECT_LT(k["/ping"].cpu_seconds, 0.010);
}

TEST(Http, UnknownPathIs404) {
  Fixture f;
  Client c("127.0.0.1", f.port());
  auto r = c.get("/nope");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Code::not_found);
  EXPECT_NE(r.status().message().find("no handler for GET /nope"), std::string::npos) << r.status().message();
  // A known path with the wrong method, and a query string, are unknown too.
  EXPECT_EQ(c.post("/ping", "{}", "application/json").status().code(), Code::not_found);
  EXPECT_EQ(c.get("/ping?x=1").status().code(), Code::not_found);
  EXPECT_TRUE(f.log.contains("refused GET /nope from 127.0.0.1:", "404")) << f.log.all();
  ASSERT_TRUE(wait_until([&] { return f.server->counters()["*"].refused == 3; }));
}

TEST(Http, HandlerErrorsBecomeStatusesAndText) {
  Fixture f;
  Client c("127.0.0.1", f.port());
  struct Case {
    const char* path;
    Code code;
    const char* text;
  };
  for (const Case& k :
       {Case{"/invalid", Code::invalid, "price out of range"}, Case{"/missing", Code::not_found, "no such sample"},
        Case{"/conflict", Code::conflict, "offer already taken"}, Case{"/broken", Code::invalid, "ledger damaged"},
        Case{"/throws", Code::invalid, "internal error"}}) {
    auto r = c.get(k.path);
    ASSERT_FALSE(r.ok()) << k.path;
    EXPECT_EQ(r.status().code(), k.code) << k.path << ": " << r.status().message();
    EXPECT_NE(r.status().message().find(k.text), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find(fmt::format("127.0.0.1:{}: GET {}", f.port(), k.path)), std::string::npos)
        << r.status().message();
  }
  EXPECT_TRUE(f.log.contains("refused GET /invalid from 127.0.0.1:", "400 price out of range")) << f.log.all();
  EXPECT_TRUE(f.log.contains("refused GET /conflict from 127.0.0.1:", "409")) << f.log.all();
  EXPECT_TRUE(f.log.contains("refused GET /broken from 127.0.0.1:", "500 ledger damaged")) << f.log.all();
  EXPECT_TRUE(f.log.contains("GET /throws threw: boom in handler")) << f.log.all();
  // The exception's text stays in the log.
  EXPECT_EQ(c.get("/throws").status().message().find("boom"), std::string::npos);
  EXPECT_TRUE(c.get("/ping").ok());
}

TEST(Http, BodyOverLimitIs413WithoutCallingTheHandler) {
  Limits limits;
  limits.max_request_bytes = 64 << 10;
  Fixture f(limits);
  Client c("127.0.0.1", f.port());
  auto over = c.post("/small", std::string(101, 'x'), "application/octet-stream");
  ASSERT_FALSE(over.ok());
  EXPECT_EQ(over.status().code(), Code::invalid);
  EXPECT_NE(over.status().message().find("body of 101 bytes over the limit of 100 bytes"), std::string::npos)
      << over.status().message();
  EXPECT_EQ(f.small_calls, 0);
  ASSERT_TRUE(c.post("/small", std::string(100, 'x'), "application/octet-stream").ok());
  EXPECT_EQ(f.small_calls, 1);
  // Over the server's request limit: /blob takes 1 MiB, the server 64 KiB in all.
  auto big = c.post("/blob", std::string(200 << 10, 'y'), "application/octet-stream");
  ASSERT_FALSE(big.ok());
  EXPECT_NE(big.status().message().find("over the limit of"), std::string::npos) << big.status().message();
  EXPECT_TRUE(f.log.contains("refused POST /small from 127.0.0.1:", "413")) << f.log.all();

  // Decided from Content-Length: a peer that announces 10 MB and sends none of it gets its
  // 413 at once, not after a read timeout.
  int fd = connect_raw(f.port());
  ASSERT_GE(fd, 0);
  auto t0 = Clock::now();
  ASSERT_TRUE(send_all(fd, "POST /small HTTP/1.1\r\nHost: x\r\nContent-Length: 10000000\r\n\r\n"));
  bool eof = false;
  std::string reply = read_all(fd, milliseconds(3000), &eof);
  EXPECT_EQ(reply.rfind("HTTP/1.1 413 ", 0), 0u) << reply;
  EXPECT_NE(reply.find("Connection: close"), std::string::npos) << reply;
  EXPECT_TRUE(eof);
  EXPECT_LT(ms_since(t0), 1500);
  ::close(fd);
  EXPECT_EQ(f.small_calls, 1);
  ASSERT_TRUE(wait_until([&] { return f.server->counters()["/small"].refused == 2; }));
  EXPECT_TRUE(c.get("/ping").ok());
}

TEST(Http, GarbageOnARawSocketLeavesTheServerServing) {
  Limits limits;
  limits.read_timeout = milliseconds(300);
  Fixture f(limits);
  uint64_t seed = 7;
  for (int i = 0; i < 8; ++i) {
    int fd = connect_raw(f.port());
    ASSERT_GE(fd, 0);
    std::string junk = random_bytes(splitmix64(seed), 64 + 300 * static_cast<size_t>(i));
    if (i % 2) junk += "\r\n\r\n";
    send_all(fd, junk);
    if (i == 3) {
      // Not closed: the server gives up on it by itself.
      read_all(fd, milliseconds(100));
    }
    ::close(fd);
  }
  // A request line that is fine, then headers that are not.
  int fd = connect_raw(f.port());
  send_all(fd, "GET /ping HTTP/1.1\r\n" + random_bytes(99, 5000) + "\r\n\r\n");
  read_all(fd, milliseconds(500));
  ::close(fd);
  // A line without end: bounded, not buffered for ever.
  fd = connect_raw(f.port());
  send_all(fd, "GET /" + std::string(40 << 10, 'a'));
  bool eof = false;
  read_all(fd, milliseconds(2000), &eof);
  EXPECT_TRUE(eof) << "the server kept a connection that sent a 40 KiB line";
  ::close(fd);

  Client c("127.0.0.1", f.port());
  auto r = c.get("/ping");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(f.log.contains("not a well-formed HTTP request from 127.0.0.1:")) << f.log.all();
  EXPECT_GE(f.server->counters()["*"].refused, 8u);
}

TEST(Http, ASilentClientIsFreedByTheReadTimeout) {
  Limits limits;
  limits.read_timeout = milliseconds(300);
  limits.threads = 2;
  Fixture f(limits);
  Client c("127.0.0.1", f.port());

  // One silent peer holds one worker; the other serves.
  int s1 = connect_raw(f.port());
  ASSERT_GE(s1, 0);
  auto t1 = Clock::now();
  std::this_thread::sleep_for(milliseconds(30));
  auto t = Clock::now();
  ASSERT_TRUE(c.get("/ping").ok());
  EXPECT_LT(ms_since(t), 200);
  bool eof = false;
  read_all(s1, milliseconds(2000), &eof);
  EXPECT_TRUE(eof);
  EXPECT_GE(ms_since(t1), 280);
  EXPECT_LT(ms_since(t1), 1000);
  ::close(s1);

  // A peer that drips its headers a byte at a time, each byte well inside the timeout, is
  // dropped too: the head must be complete within one read timeout.
  int drip = connect_raw(f.port());
  ASSERT_GE(drip, 0);
  auto td = Clock::now();
  std::string head = "GET /ping HTTP/1.1\r\nHost: x\r\nX-Slow: " + std::string(100, 's');
  bool dropped = false;
  for (char ch : head) {
    if (!send_all(drip, std::string_view(&ch, 1))) {
      dropped = true;
      break;
    }
    bool gone = false;
    read_all(drip, milliseconds(50), &gone);
    if (gone) {
      dropped = true;
      break;
    }
  }
  EXPECT_TRUE(dropped);
  EXPECT_GE(ms_since(td), 280);
  EXPECT_LT(ms_since(td), 1000);
  ::close(drip);

  // Two silent peers hold both workers: a request waits until the timeout frees one.
  int a = connect_raw(f.port()), b = connect_raw(f.port());
  ASSERT_GE(a, 0);
  ASSERT_GE(b, 0);
  auto t2 = Clock::now();
  std::this_thread::sleep_for(milliseconds(50));
  auto r = c.get("/ping");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_GE(ms_since(t2), 250);
  EXPECT_LT(ms_since(t2), 1300);
  ::close(a);
  ::close(b);
}

TEST(Http, ClientTimesOutOnAServerThatNeverAnswers) {
  uint16_t port = 0;
  int l = listen_raw(port);  // never accept()ed: the kernel completes the handshake
  ASSERT_GE(l, 0);
  Limits limits;
  limits.read_timeout = milliseconds(300);
  Client c("127.0.0.1", port, limits);
  auto t = Clock::now();
  auto r = c.post("/echo", R"({"n":1})", "application/json");
  auto took = ms_since(t);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Code::io);
  EXPECT_NE(r.status().message().find(fmt::format("127.0.0.1:{}: POST /echo: timed out after 300 ms", port)),
            std::string::npos)
      << r.status().message();
  EXPECT_GE(took, 290);
  EXPECT_LT(took, 800);
  EXPECT_GT(c.bytes_sent(), 0u);  // the request went out; nothing came back
  EXPECT_EQ(c.bytes_received(), 0u);
  ::close(l);
}

TEST(Http, ClientReportsRefusedAndResetConnections) {
  uint16_t port = 0;
  int l = listen_raw(port);
  ::close(l);  // nothing listens there now
  Client c("127.0.0.1", port);
  auto r = c.get("/ping");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Code::io);
  EXPECT_NE(r.status().message().find(fmt::format("127.0.0.1:{}: GET /ping: cannot connect: connection refused", port)),
            std::string::npos)
      << r.status().message();

  // A server that reads the request and closes without a word.
  l = listen_raw(port);
  std::thread peer([l] {
    int s = ::accept(l, nullptr, nullptr);
    read_head(s);
    ::close(s);
  });
  Client c2("127.0.0.1", port);
  auto r2 = c2.get("/ping");
  peer.join();
  ASSERT_FALSE(r2.ok());
  EXPECT_EQ(r2.status().code(), Code::io);
  EXPECT_NE(r2.status().message().find("connection closed"), std::string::npos) << r2.status().message();
  ::close(l);
}

TEST(Http, ClientConnectTimesOut) {
  // A listener with a full accept queue: Linux drops further SYNs, so connect() hangs.
  uint16_t port = 0;
  int l = listen_raw(port, 0);
  ASSERT_GE(l, 0);
  std::vector<int> fillers;
  for (int i = 0; i < 2; ++i) {
    int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port);
    ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a));
    fillers.push_back(fd);
  }
  Limits limits;
  limits.connect_timeout = milliseconds(300);
  Client c("127.0.0.1", port, limits);
  auto t = Clock::now();
  auto r = c.get("/ping");
  auto took = ms_since(t);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Code::io);
  EXPECT_NE(r.status().message().find("cannot connect: timed out after 300 ms"), std::string::npos)
      << r.status().message();
  EXPECT_GE(took, 290);
  EXPECT_LT(took, 800);
  for (int fd : fillers) ::close(fd);
  ::close(l);
}

TEST(Http, PeersThatVanishDoNotSignalTheProcess) {
  // With SIGPIPE at its default, one send() without MSG_NOSIGNAL to a vanished peer would
  // end this test binary.
  struct sigaction dfl {
  }, old{};
  dfl.sa_handler = SIG_DFL;
  sigaction(SIGPIPE, &dfl, &old);
  {
    Fixture f;
    struct sigaction now {};
    sigaction(SIGPIPE, nullptr, &now);
    EXPECT_EQ(now.sa_handler, SIG_DFL) << "creating a Server changed the process's SIGPIPE disposition";
    for (int i = 0; i < 5; ++i) {
      int fd = connect_raw(f.port());
      ASSERT_GE(fd, 0);
      send_all(fd, "GET /burn HTTP/1.1\r\nHost: x\r\n\r\n");
      linger lg{1, 0};  // close with a reset, while the handler runs
      setsockopt(fd, SOL_SOCKET, SO_LINGER, &lg, sizeof(lg));
      ::close(fd);
    }
    ASSERT_TRUE(wait_until([&] { return f.server->counters()["/burn"].requests == 5; }));
    Client c("127.0.0.1", f.port());
    EXPECT_TRUE(c.get("/ping").ok());
    // A client whose server vanishes mid-request: a big POST to a peer that closes at once.
    uint16_t port = 0;
    int l = listen_raw(port);
    std::thread peer([l] {
      int s = ::accept(l, nullptr, nullptr);
      linger lg{1, 0};
      setsockopt(s, SOL_SOCKET, SO_LINGER, &lg, sizeof(lg));
      ::close(s);
    });
    Client c2("127.0.0.1", port);
    auto r = c2.post("/blob", std::string(8 << 20, 'z'), "application/octet-stream");
    peer.join();
    ::close(l);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), Code::io) << r.status().message();
  }
  sigaction(SIGPIPE, &old, nullptr);
}

TEST(Http, ClientRefusesHugeReplies) {
  uint16_t port = 0;
  int l = listen_raw(port);
  ASSERT_GE(l, 0);
  // Each case: what the fake server sends after reading the request head. It then keeps
  // sending filler until the client hangs up (so only the client's refusal ends a case).
  struct Case {
    std::string head;
    std::string filler;
    const char* expect;
  };
  std::string chunk = "3e8\r\n" + std::string(1000, 'c') + "\r\n";
  std::string many_headers = "HTTP/1.1 200 OK\r\n";
  for (int i = 0; i < 5000; ++i) many_headers += fmt::format("X-H{}: {}\r\n", i, std::string(20, 'v'));
  std::vector<Case> cases = {
      {"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 10485760\r\n\r\n", std::string(4096, 'x'),
       "response over 4194304 bytes"},
      {"HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n", chunk, "response over 4194304 bytes"},
      {"HTTP/1.1 200 OK\r\nConnection: close\r\n\r\n", std::string(65536, 'u'), "response over 4194304 bytes"},
      {"HTTP/1.1 200 " + std::string(20000, 'R'), std::string(100, 'R'), "line over 8192 bytes"},
      {many_headers, "X-More: 1\r\n", "headers over 65536 bytes"},
  };
  std::atomic<bool> done{false};
  std::thread peer([&] {
    for (const Case& k : cases) {
      int s = ::accept(l, nullptr, nullptr);
      if (s < 0) return;
      read_head(s);
      bool ok = send_all(s, k.head);
      for (int i = 0; ok && i < 100000 && !done; ++i) ok = send_all(s, k.filler);
      ::close(s);
    }
  });
  Limits limits;
  limits.read_timeout = milliseconds(2000);
  for (const Case& k : cases) {
    Client c("127.0.0.1", port, limits);
    g_peak_alloc = 0;
    g_track_alloc = true;
    auto t = Clock::now();
    auto r = c.get("/catalogue");
    auto took = ms_since(t);
    g_track_alloc = false;
    ASSERT_FALSE(r.ok()) << k.expect;
    EXPECT_EQ(r.status().code(), Code::invalid) << r.status().message();
    EXPECT_NE(r.status().message().find(k.expect), std::string::npos) << r.status().message();
    EXPECT_LT(took, 1500) << k.expect;  // refused as it read, not by a timeout
    // At most the limit plus the framing around it was read, never the whole 10 MB.
    EXPECT_LT(c.bytes_received(), (4u << 20) * 2 + (256u << 10)) << k.expect;
    // Never a buffer for what the peer announced or kept sending: at most the limit's worth.
    EXPECT_LT(g_peak_alloc.load(), 8u << 20) << k.expect;
  }
  // The announced 10 MB: refused on its header, having read next to none of it.
  done = true;
  peer.join();
  ::close(l);
}

TEST(Http, RefusedOnContentLengthReadsNothingMore) {
  uint16_t port = 0;
  int l = listen_raw(port);
  std::thread peer([l] {
    int s = ::accept(l, nullptr, nullptr);
    read_head(s);
    send_all(s, "HTTP/1.1 200 OK\r\nContent-Length: 10485760\r\n\r\n" + std::string(4096, 'x'));
    read_all(s, milliseconds(3000));  // until the client hangs up
    ::close(s);
  });
  Client c("127.0.0.1", port);
  g_peak_alloc = 0;
  g_track_alloc = true;
  auto r = c.get("/x");
  g_track_alloc = false;
  peer.join();
  ::close(l);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("response over 4194304 bytes"), std::string::npos) << r.status().message();
  EXPECT_LT(c.bytes_received(), 64u << 10);
  EXPECT_LT(g_peak_alloc.load(), 1u << 20);
}

TEST(Http, ClientChecksWhatItSends) {
  Fixture f;
  Client c("127.0.0.1", f.port());
  for (const char* p : {"", "ping", "/a b", "/a\r\nX: y", "/caf\xc3\xa9"}) {
    auto r = c.get(p);
    ASSERT_FALSE(r.ok()) << p;
    EXPECT_EQ(r.status().code(), Code::invalid);
  }
  EXPECT_EQ(c.post("/echo", "{}", "application/json\r\nX-Evil: 1").status().code(), Code::invalid);
  EXPECT_EQ(c.bytes_sent(), 0u);
}

TEST(Http, Lifecycle) {
  LogSink log;
  auto s = Server::listen("127.0.0.1", 0, {}, log.logger());
  ASSERT_TRUE(s.ok());
  auto& server = *s;
  // The port is taken while the server exists.
  auto clash = Server::listen("127.0.0.1", server->port(), {}, nullptr);
  ASSERT_FALSE(clash.ok());
  EXPECT_EQ(clash.status().code(), Code::io);
  EXPECT_NE(clash.status().message().find(fmt::format("cannot listen on 127.0.0.1:{}", server->port())),
            std::string::npos)
      << clash.status().message();

  server->handle("GET", "/a", 0, [](const Request&) -> Result<Reply> { return Reply{}; });
  server->handle("GET", "/a", 0, [](const Request&) -> Result<Reply> { return Error(Code::io, "second"); });
  ASSERT_TRUE(server->start().ok());
  EXPECT_EQ(server->start().code(), Code::conflict);
  server->handle("GET", "/late", 0, [](const Request&) -> Result<Reply> { return Reply{}; });
  EXPECT_TRUE(log.contains("second handler for GET /a"));
  EXPECT_TRUE(log.contains("GET /late registered after start"));
  Client c("127.0.0.1", server->port());
  EXPECT_TRUE(c.get("/a").ok());
  EXPECT_EQ(c.get("/late").status().code(), Code::not_found);

  // stop() does not wait out a silent connection's read timeout (5 s here).
  int idle = connect_raw(server->port());
  std::this_thread::sleep_for(milliseconds(50));
  auto t = Clock::now();
  server->stop();
  EXPECT_LT(ms_since(t), 1000);
  server->stop();
  EXPECT_EQ(server->start().code(), Code::conflict);
  ::close(idle);
  EXPECT_EQ(c.get("/a").status().code(), Code::io);

  // Never started: stop() releases the port.
  auto s2 = Server::listen("127.0.0.1", 0, {}, nullptr);
  ASSERT_TRUE(s2.ok());
  uint16_t p2 = (*s2)->port();
  (*s2)->stop();
  EXPECT_EQ(connect_raw(p2), -1);
}

// ----- the proxy -----

TEST(Proxy, CountsBytesAndPassesHalfCloses) {
  uint16_t port = 0;
  int l = listen_raw(port);
  std::atomic<size_t> target_got{0};
  std::thread target([&] {
    int s = ::accept(l, nullptr, nullptr);
    bool eof = false;
    target_got = read_all(s, milliseconds(5000), &eof).size();  // until the client's half-close
    if (eof) send_all(s, random_bytes(5, 50000));
    ::close(s);
  });
  auto p = TcpProxy::start(port, milliseconds(0));
  ASSERT_TRUE(p.ok()) << p.status().message();
  int c = connect_raw((*p)->port());
  ASSERT_GE(c, 0);
  std::string up = random_bytes(4, 100000);
  ASSERT_TRUE(send_all(c, up));
  ::shutdown(c, SHUT_WR);
  bool eof = false;
  std::string down = read_all(c, milliseconds(5000), &eof);
  target.join();
  EXPECT_TRUE(eof);
  EXPECT_EQ(target_got, up.size());
  EXPECT_EQ(down, random_bytes(5, 50000));
  EXPECT_EQ((*p)->bytes_up(), 100000u);
  EXPECT_EQ((*p)->bytes_down(), 50000u);
  EXPECT_EQ((*p)->connections(), 1u);
  ::close(c);
  ::close(l);
}

TEST(Proxy, DelaysEachDirection) {
  uint16_t port = 0;
  int l = listen_raw(port);
  Clock::time_point got_ping;
  std::thread target([&] {
    int s = ::accept(l, nullptr, nullptr);
    char buf[4];
    size_t n = 0;
    while (n < 4) {
      ssize_t k = ::recv(s, buf + n, 4 - n, 0);
      if (k <= 0) break;
      n += static_cast<size_t>(k);
    }
    got_ping = Clock::now();
    send_all(s, "pong");
    read_all(s, milliseconds(2000));
    ::close(s);
  });
  auto p = TcpProxy::start(port, milliseconds(100));
  ASSERT_TRUE(p.ok()) << p.status().message();
  int c = connect_raw((*p)->port());
  auto t0 = Clock::now();
  send_all(c, "ping");
  char buf[4];
  size_t n = 0;
  while (n < 4) {
    ssize_t k = ::recv(c, buf + n, 4 - n, 0);
    if (k <= 0) break;
    n += static_cast<size_t>(k);
  }
  auto t2 = Clock::now();
  ::close(c);
  target.join();
  ::close(l);
  ASSERT_EQ(std::string(buf, n), "pong");
  auto one_way = std::chrono::duration_cast<milliseconds>(got_ping - t0).count();
  auto back = std::chrono::duration_cast<milliseconds>(t2 - got_ping).count();
  EXPECT_GE(one_way, 100);
  EXPECT_LT(one_way, 300);
  EXPECT_GE(back, 100);
  EXPECT_LT(back, 300);
}

TEST(Proxy, ClosesWhenTheTargetRefusesAndOnStop) {
  uint16_t port = 0;
  int l = listen_raw(port);
  ::close(l);  // nothing listens on the target port
  auto p = TcpProxy::start(port, milliseconds(0));
  ASSERT_TRUE(p.ok());
  int c = connect_raw((*p)->port());
  ASSERT_GE(c, 0);
  bool eof = false;
  read_all(c, milliseconds(2000), &eof);
  EXPECT_TRUE(eof) << "the client of a refused target was left open";
  ::close(c);

  // stop() drops open connections and returns at once.
  l = listen_raw(port);
  auto p2 = TcpProxy::start(port, milliseconds(50));
  ASSERT_TRUE(p2.ok());
  int c2 = connect_raw((*p2)->port());
  send_all(c2, "held in the delay queue");
  auto t = Clock::now();
  (*p2)->stop();
  (*p2)->stop();
  EXPECT_LT(ms_since(t), 200);
  read_all(c2, milliseconds(1000), &eof);
  EXPECT_TRUE(eof);
  EXPECT_EQ(connect_raw((*p2)->port()), -1);
  ::close(c2);
  ::close(l);
}

TEST(Proxy, ManyConnectionsAtOnce) {
  Fixture f;
  auto p = TcpProxy::start(f.port(), milliseconds(10));
  ASSERT_TRUE(p.ok());
  std::vector<std::thread> ts;
  std::atomic<int> ok{0};
  for (int i = 0; i < 8; ++i) {
    ts.emplace_back([&, i] {
      Client c("127.0.0.1", (*p)->port());
      for (int k = 0; k < 5; ++k) {
        if (c.post("/echo", fmt::format(R"({{"n": {}}})", i * 10 + k), "application/json").ok()) ++ok;
      }
    });
  }
  for (auto& t : ts) t.join();
  EXPECT_EQ(ok, 40);
  EXPECT_EQ((*p)->connections(), 40u);
}

// Runs a command, returning its exit status; output to `out`.
int run(const std::string& cmd, std::string* out = nullptr) {
  std::string full = "{ " + cmd + "; } 2>&1";
  FILE* f = ::popen(full.c_str(), "r");
  if (!f) return -1;
  std::string s;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), f)) > 0) s.append(buf, n);
  int rc = ::pclose(f);
  if (out) *out = s;
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

TEST(Proxy, CarriesGitDaemonProtocol) {
  std::string out;
  ASSERT_EQ(run("git --version", &out), 0) << "git is required (Debian package git): " << out;
  ASSERT_TRUE(std::filesystem::exists("/usr/lib/git-core/git-daemon"))
      << "git daemon is required (/usr/lib/git-core/git-daemon, Debian package git)";
  auto dir = std::filesystem::temp_directory_path() / fmt::format("xmap-net-test-{}", ::getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir / "base");
  std::string d = dir.string();
  std::string env = fmt::format(
      // Exported for every command of the chain (a fresh machine has no git identity).
      "export HOME='{0}' GIT_CONFIG_NOSYSTEM=1 GIT_AUTHOR_NAME=t GIT_AUTHOR_EMAIL=t@x GIT_COMMITTER_NAME=t "
      "GIT_COMMITTER_EMAIL=t@x GIT_AUTHOR_DATE='@1700000000 +0000' GIT_COMMITTER_DATE='@1700000000 +0000'; ",
      d);
  ASSERT_EQ(run(env + fmt::format("git init -q -b main '{0}/work' && cd '{0}/work' && echo map > f && "
                                  "git add f && git commit -q -m one && git clone -q --bare . '{0}/base/repo.git'",
                                  d),
                &out),
            0)
      << out;
  std::string head;
  ASSERT_EQ(run(env + fmt::format("git -C '{}/base/repo.git' rev-parse refs/heads/main", d), &head), 0) << head;
  head = head.substr(0, 40);

  // A free port for the daemon (freed again just before it binds it; --reuseaddr).
  uint16_t dport = 0;
  int probe = listen_raw(dport);
  ::close(probe);
  std::vector<std::string> args = {"git",
                                   "daemon",
                                   "--export-all",
                                   "--base-path=" + d + "/base",
                                   fmt::format("--port={}", dport),
                                   "--listen=127.0.0.1",
                                   "--reuseaddr"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  // The daemon's chatter (each readiness probe below is "the remote end hung up") goes to a
  // file, shown if the test fails.
  std::string daemon_log = d + "/daemon.log";
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 2, daemon_log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = -1;
  int spawned = posix_spawnp(&pid, "git", &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ASSERT_EQ(spawned, 0) << "cannot run git daemon";
  bool up = wait_until(
      [&] {
        int fd = connect_raw(dport);
        if (fd >= 0) ::close(fd);
        return fd >= 0;
      },
      milliseconds(5000));
  if (up) {
    auto p = TcpProxy::start(dport, milliseconds(20));
    ASSERT_TRUE(p.ok()) << p.status().message();
    std::string refs;
    int rc = run(env + fmt::format("git ls-remote git://127.0.0.1:{}/repo.git", (*p)->port()), &refs);
    EXPECT_EQ(rc, 0) << refs;
    EXPECT_NE(refs.find(head + "\trefs/heads/main"), std::string::npos) << refs;
    EXPECT_GT((*p)->bytes_up(), 0u);
    EXPECT_GT((*p)->bytes_down(), (*p)->bytes_up());
    EXPECT_EQ((*p)->connections(), 1u);
  }
  ::kill(pid, SIGTERM);
  int status = 0;
  ::waitpid(pid, &status, 0);
  std::string log_text;
  {
    std::ifstream in(daemon_log);
    log_text.assign(std::istreambuf_iterator<char>(in), {});
  }
  std::filesystem::remove_all(dir);
  ASSERT_TRUE(up) << "git daemon did not start on port " << dport << ":\n" << log_text;
  EXPECT_FALSE(HasFailure()) << "git daemon said:\n" << log_text;
}

// ----- bytes on the wire -----

TEST(Net, ClientBytesEqualTheProxysMeasure) {
  Limits limits;
  limits.max_request_bytes = 256 << 10;
  Fixture f(limits);
  auto p = TcpProxy::start(f.port(), milliseconds(0));
  ASSERT_TRUE(p.ok());
  const uint16_t pp = (*p)->port();
  Client c("127.0.0.1", pp);
  auto settle = [&] {
    EXPECT_TRUE(wait_until([&] { return (*p)->bytes_up() == c.bytes_sent(); }))
        << (*p)->bytes_up() << " vs " << c.bytes_sent();
    EXPECT_EQ((*p)->bytes_down(), c.bytes_received());
  };

  uint64_t before = (*p)->bytes_up();
  ASSERT_TRUE(c.get("/ping").ok());
  settle();
  EXPECT_EQ((*p)->bytes_up() - before, Client::get_overhead("127.0.0.1", pp, "/ping"));

  for (size_t n : {size_t{0}, size_t{9}, size_t{10}, size_t{99}, size_t{12345}, size_t{200000}}) {
    before = (*p)->bytes_up();
    auto r = c.post("/blob", std::string(n, 'b'), "application/octet-stream");
    ASSERT_TRUE(r.ok()) << n << ": " << r.status().message();
    EXPECT_EQ(r->body, std::to_string(n));
    settle();
    EXPECT_EQ((*p)->bytes_up() - before - n,
              Client::request_overhead("127.0.0.1", pp, "/blob", "application/octet-stream", n))
        << n;
  }
  // Refusals count too, the 413 whose body the server never read included.
  ASSERT_FALSE(c.post("/nope", "{}", "application/json").ok());
  settle();
  ASSERT_FALSE(c.post("/small", std::string(5000, 's'), "text/plain").ok());
  settle();
  EXPECT_EQ(Client::request_overhead("127.0.0.1", pp, "/blob", "a/b", 9) + 1,
            Client::request_overhead("127.0.0.1", pp, "/blob", "a/b", 10));

  // And the server saw every one of those bytes.
  ASSERT_TRUE(wait_until([&] {
    uint64_t in = 0;
    for (auto& [path, k] : f.server->counters()) in += k.bytes_in;
    return in == c.bytes_sent();
  })) << c.bytes_sent();
  uint64_t out = 0;
  for (auto& [path, k] : f.server->counters()) out += k.bytes_out;
  EXPECT_EQ(out, c.bytes_received());
}

}  // namespace
}  // namespace xmap::net
