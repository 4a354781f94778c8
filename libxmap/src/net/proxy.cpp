#include "xmap/net/proxy.h"

#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <deque>
#include <list>
#include <mutex>
#include <system_error>
#include <thread>
#include <vector>

namespace xmap::net {
namespace {

using Clock = std::chrono::steady_clock;

constexpr size_t kMaxQueued = 4 << 20;
constexpr size_t kReadSize = 64 << 10;
// What a queued chunk costs besides its bytes, counted against kMaxQueued so that a peer
// writing a byte at a time cannot make the queue's memory outgrow its byte count.
constexpr size_t kChunkOverhead = 128;

struct Chunk {
  Clock::time_point due;
  std::string data;
  size_t off = 0;
};

// One direction of a connection: bytes read from `src` wait here until due, then go to `dst`.
struct Pipe {
  std::deque<Chunk> queue;
  size_t queued = 0;
  bool src_eof = false;   // src sent FIN
  bool dst_shut = false;  // and it was passed on, after the queue drained
  bool ready(Clock::time_point now) const { return !queue.empty() && queue.front().due <= now; }
};

struct Link {
  int client = -1, server = -1;
  bool connecting = true;
  bool dead = false;
  Pipe up, down;  // client -> server, server -> client
};

void close_fd(int& fd) {
  if (fd >= 0) ::close(fd);
  fd = -1;
}

// The addresses of host:port, for a listener (passive) or a connect.
Result<std::vector<sockaddr_storage>> resolve(const std::string& host, uint16_t port, bool passive,
                                              std::vector<socklen_t>& lens) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_NUMERICSERV | (passive ? AI_PASSIVE : 0);
  addrinfo* res = nullptr;
  std::string service = std::to_string(port);
  int rc = getaddrinfo(host.c_str(), service.c_str(), &hints, &res);
  if (rc != 0) return Error(Code::io, "cannot resolve '{}': {}", host, gai_strerror(rc));
  std::vector<sockaddr_storage> out;
  for (addrinfo* ai = res; ai; ai = ai->ai_next) {
    sockaddr_storage ss{};
    std::memcpy(&ss, ai->ai_addr, ai->ai_addrlen);
    out.push_back(ss);
    lens.push_back(ai->ai_addrlen);
  }
  freeaddrinfo(res);
  if (out.empty()) return Error(Code::io, "cannot resolve '{}': no address", host);
  return out;
}

}  // namespace

struct TcpProxy::Impl {
  std::chrono::milliseconds delay{0};
  int listener = -1;
  int wake[2] = {-1, -1};
  uint16_t port = 0;
  sockaddr_storage target{};
  socklen_t target_len = 0;
  std::atomic<uint64_t> up{0}, down{0}, accepted{0};
  std::list<Link> links;
  std::vector<char> scratch = std::vector<char>(kReadSize);
  Clock::time_point accept_resume{};
  std::thread thread;
  std::mutex stop_mu;
  bool stopped = false;

  ~Impl() {
    close_fd(listener);
    close_fd(wake[0]);
    close_fd(wake[1]);
  }

  void kill(Link& l) {
    close_fd(l.client);
    close_fd(l.server);
    l.dead = true;
  }

  void accept_all(Clock::time_point now) {
    for (;;) {
      int c = ::accept4(listener, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
      if (c < 0) {
        // Out of descriptors or memory: the listener stays readable, so polling it again at
        // once would spin; connections wait in the backlog for a while instead.
        if (errno == EMFILE || errno == ENFILE || errno == ENOBUFS || errno == ENOMEM) {
          accept_resume = now + std::chrono::milliseconds(100);
        }
        return;  // EAGAIN, or a connection that vanished before we took it
      }
      ++accepted;
      int s = ::socket(target.ss_family, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
      if (s < 0) {
        ::close(c);
        continue;
      }
      int one = 1;
      setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
      setsockopt(s, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
      int rc = ::connect(s, reinterpret_cast<const sockaddr*>(&target), target_len);
      if (rc != 0 && errno != EINPROGRESS) {
        ::close(c);
        ::close(s);
        continue;
      }
      Link& l = links.emplace_back();
      l.client = c;
      l.server = s;
      l.connecting = rc != 0;
    }
  }

  // Reads what `src` has into `p`; false when the link must die.
  bool pull(int src, Pipe& p, std::atomic<uint64_t>& count, Clock::time_point now) {
    ssize_t n = ::recv(src, scratch.data(), scratch.size(), MSG_DONTWAIT);
    if (n > 0) {
      count += static_cast<uint64_t>(n);
      p.queued += static_cast<size_t>(n) + kChunkOverhead;
      p.queue.push_back(Chunk{now + delay, std::string(scratch.data(), static_cast<size_t>(n)), 0});
      return true;
    }
    if (n == 0) {
      p.src_eof = true;
      return true;
    }
    return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
  }

  // Writes the chunks of `p` that are due to `dst`; false when the link must die.
  bool push(int dst, Pipe& p, Clock::time_point now) {
    while (p.ready(now)) {
      Chunk& c = p.queue.front();
      ssize_t n = ::send(dst, c.data.data() + c.off, c.data.size() - c.off, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0) return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
      c.off += static_cast<size_t>(n);
      p.queued -= static_cast<size_t>(n);
      if (c.off < c.data.size()) return true;
      p.queued -= kChunkOverhead;
      p.queue.pop_front();
    }
    return true;
  }

  void run() {
    std::vector<pollfd> fds;
    std::vector<std::pair<Link*, bool>> owners;  // per pollfd after the first two: link, is client
    for (;;) {
      auto now = Clock::now();
      fds.clear();
      owners.clear();
      fds.push_back({wake[0], POLLIN, 0});
      Clock::time_point next = Clock::time_point::max();
      if (now >= accept_resume) {
        fds.push_back({listener, POLLIN, 0});
      } else {
        fds.push_back({-1, 0, 0});
        next = accept_resume;
      }
      for (Link& l : links) {
        for (bool is_client : {true, false}) {
          Pipe& in = is_client ? l.up : l.down;   // what this socket reads into
          Pipe& out = is_client ? l.down : l.up;  // what this socket is written from
          short ev = 0;
          if (!is_client && l.connecting) {
            ev = POLLOUT;  // the connect completing
          } else {
            if (!in.src_eof && in.queued < kMaxQueued) ev |= POLLIN;
            if (out.ready(now)) ev |= POLLOUT;
          }
          if (!out.queue.empty() && out.queue.front().due > now) next = std::min(next, out.queue.front().due);
          // A socket with nothing to wait for stays out of the set: poll reports hang-ups
          // whatever the events, and a finished direction would spin.
          if (ev == 0) continue;
          fds.push_back({is_client ? l.client : l.server, ev, 0});
          owners.emplace_back(&l, is_client);
        }
      }
      int timeout = -1;
      if (next != Clock::time_point::max()) {
        auto ms = std::chrono::ceil<std::chrono::milliseconds>(next - now).count();
        timeout = static_cast<int>(std::max<int64_t>(ms, 0));
      }
      int rc = ::poll(fds.data(), fds.size(), timeout);
      if (rc < 0 && errno != EINTR) return;
      if (fds[0].revents) return;  // stop()
      now = Clock::now();
      if (fds[1].revents & POLLIN) accept_all(now);
      for (size_t i = 2; i < fds.size(); ++i) {
        auto [l, is_client] = owners[i - 2];
        short re = fds[i].revents;
        if (l->dead || re == 0) continue;
        if (!is_client && l->connecting) {
          int err = 0;
          socklen_t len = sizeof(err);
          if (getsockopt(l->server, SOL_SOCKET, SO_ERROR, &err, &len) != 0 || err != 0) {
            kill(*l);
            continue;
          }
          l->connecting = false;
          continue;
        }
        int fd = is_client ? l->client : l->server;
        Pipe& in = is_client ? l->up : l->down;
        Pipe& out = is_client ? l->down : l->up;
        // A hang-up or error with POLLIN asked for shows up as recv() returning 0 or failing;
        // without, as send() failing.
        bool ok = !(re & POLLERR);
        if (ok && (fds[i].events & POLLIN) && (re & (POLLIN | POLLHUP))) ok = pull(fd, in, is_client ? up : down, now);
        if (ok && (fds[i].events & POLLOUT) && (re & (POLLOUT | POLLHUP))) ok = push(fd, out, now);
        if (!ok) kill(*l);
      }
      // Half-closes pass on once what came before them is delivered; a link whose two
      // directions are both done is closed.
      for (Link& l : links) {
        if (l.dead || l.connecting) continue;
        for (bool to_server : {true, false}) {
          Pipe& p = to_server ? l.up : l.down;
          if (p.src_eof && p.queue.empty() && !p.dst_shut) {
            ::shutdown(to_server ? l.server : l.client, SHUT_WR);
            p.dst_shut = true;
          }
        }
        if (l.up.dst_shut && l.down.dst_shut) kill(l);
      }
      links.remove_if([](const Link& l) { return l.dead; });
    }
  }
};

TcpProxy::TcpProxy(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

TcpProxy::~TcpProxy() { stop(); }

Result<std::unique_ptr<TcpProxy>> TcpProxy::start(uint16_t target_port, std::chrono::milliseconds delay,
                                                  const std::string& host) {
  auto impl = std::make_unique<Impl>();
  impl->delay = std::max(delay, std::chrono::milliseconds(0));
  std::vector<socklen_t> tlens;
  XMAP_ASSIGN(auto targets, resolve(host, target_port, false, tlens));
  impl->target = targets[0];
  impl->target_len = tlens[0];

  std::vector<socklen_t> llens;
  XMAP_ASSIGN(auto locals, resolve(host, 0, true, llens));
  int err = 0;
  for (size_t i = 0; i < locals.size() && impl->listener < 0; ++i) {
    int fd = ::socket(locals[i].ss_family, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (fd < 0) {
      err = errno;
      continue;
    }
    if (::bind(fd, reinterpret_cast<const sockaddr*>(&locals[i]), llens[i]) != 0 || ::listen(fd, 128) != 0) {
      err = errno;
      ::close(fd);
      continue;
    }
    impl->listener = fd;
  }
  if (impl->listener < 0) return Error(Code::io, "proxy cannot listen on {}: {}", host, std::strerror(err));
  sockaddr_storage ss{};
  socklen_t len = sizeof(ss);
  if (getsockname(impl->listener, reinterpret_cast<sockaddr*>(&ss), &len) != 0) {
    return Error(Code::io, "proxy: getsockname: {}", std::strerror(errno));
  }
  impl->port = ntohs(ss.ss_family == AF_INET6 ? reinterpret_cast<sockaddr_in6*>(&ss)->sin6_port
                                              : reinterpret_cast<sockaddr_in*>(&ss)->sin_port);
  if (::pipe2(impl->wake, O_NONBLOCK | O_CLOEXEC) != 0) {
    return Error(Code::io, "proxy: pipe: {}", std::strerror(errno));
  }
  Impl* raw = impl.get();
  try {
    impl->thread = std::thread([raw] { raw->run(); });
  } catch (const std::system_error& e) {
    return Error(Code::io, "proxy: cannot start a thread: {}", e.what());
  }
  return std::unique_ptr<TcpProxy>(new TcpProxy(std::move(impl)));
}

uint16_t TcpProxy::port() const { return impl_->port; }
uint64_t TcpProxy::bytes_up() const { return impl_->up; }
uint64_t TcpProxy::bytes_down() const { return impl_->down; }
uint64_t TcpProxy::connections() const { return impl_->accepted; }

void TcpProxy::stop() {
  std::lock_guard<std::mutex> lock(impl_->stop_mu);
  if (impl_->stopped) return;
  impl_->stopped = true;
  char b = 1;
  while (::write(impl_->wake[1], &b, 1) < 0 && errno == EINTR) {
  }
  if (impl_->thread.joinable()) impl_->thread.join();
  for (Link& l : impl_->links) impl_->kill(l);
  impl_->links.clear();
  close_fd(impl_->listener);
}

}  // namespace xmap::net
