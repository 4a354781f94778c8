// xmap serve: one robot's presence on the network. Its repository is served by a real git
// daemon (git://, read-only: buyers fetch, nobody pushes into a robot), and the market endpoint
// (xmap-protocol(5)) answers hellos, catalogues, tenders, advisories, advertisements and
// receipts. Runs until SIGINT or SIGTERM.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <charconv>
#include <cstdio>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "market.h"
#include "process.h"
#include "xmap/model/codec.h"
#include "xmap/net/json.h"


namespace xmap::cli {
namespace {

struct ServeArgs {
  std::string listen = "127.0.0.1:0";
  int git_port = 0;
  std::string ready_file;
  std::string agent;
  std::string log;
  int timeout_ms = 5000;
  size_t max_sample = kMaxSampleBytes;
  bool published = false;  // serve what `xmap market publish` froze, not the live branch
  std::string git_url;     // the git URL told to peers (a proxy's), default git daemon's
};

// git daemon, read-only, exporting just this repository.
class GitDaemon {
 public:
  static Result<std::unique_ptr<GitDaemon>> start(const std::string& git_dir, const std::string& host, uint16_t port,
                                                  const std::string& log) {
    namespace fs = std::filesystem;
    fs::path dir = fs::canonical(git_dir);
    // git-daemon itself, not the `git daemon` wrapper, which would outlive a killed serve
    // (the wrapper forks the daemon and only the wrapper would get PR_SET_PDEATHSIG).
    XMAP_ASSIGN(std::string exec_path, git_exec_path());
    std::string program = exec_path + "/git-daemon";
    std::vector<std::string> args = {program,
                                     "--reuseaddr",
                                     "--strict-paths",
                                     "--export-all",
                                     "--informative-errors",
                                     "--base-path=" + dir.parent_path().string(),
                                     "--listen=" + host,
                                     "--port=" + std::to_string(port),
                                     dir.string()};
    // The daemon must die with serve, even when serve is killed with SIGKILL, and must not
    // inherit serve's blocked SIGINT and SIGTERM or its ignored SIGPIPE: spawn sees to both.
    // It runs itself (and upload-pack) again for each connection by name, from PATH.
    const char* path = std::getenv("PATH");
    XMAP_ASSIGN(pid_t pid, spawn(args, "", {"PATH=" + exec_path + ":" + (path ? path : "/usr/bin:/bin")}, log));
    auto d = std::unique_ptr<GitDaemon>(new GitDaemon(pid));
    d->url = fmt::format("git://{}:{}/{}", host, port, dir.filename().string());
    for (int i = 0; i < 200; ++i) {  // up to 10 s for it to listen
      if (accepts(host, port)) return d;
      int status = 0;
      if (::waitpid(pid, &status, WNOHANG) == pid) {
        d->pid_ = 0;
        return Error(Code::io, "git daemon exited at start (is port {} of {} taken?)", port, host);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return Error(Code::io, "git daemon did not listen on {}:{} within 10 s", host, port);
  }
  ~GitDaemon() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    int status = 0;
    ::waitpid(pid_, &status, 0);
  }
  std::string url;

 private:
  explicit GitDaemon(pid_t pid) : pid_(pid) {}
  pid_t pid_;
};

// The robot as the market sees it. Handlers run on the server's threads; everything that
// touches the repository or the localiser holds the lock (libgit2 handles are not shared
// across threads), and the view is brought up to the branch's head before each answer.
class Robot {
 public:
  Robot(Repository repo, std::string agent, std::string git_url, std::unique_ptr<ProductPolicy> policy,
        size_t max_sample, bool published)
      : repo_(std::move(repo)), agent_(std::move(agent)), git_url_(std::move(git_url)), policy_(std::move(policy)),
        max_sample_(max_sample), published_(published) {}

  Result<net::Reply> hello() {
    std::lock_guard lock(mu_);
    XMAP_TRY(refresh());
    nlohmann::json j = {{"protocol", kProtocol}, {"agent", agent_}, {"git", git_url_}, {"head", head_.hex()},
                        {"format", repo_.format().serialize()}};
    if (published_) j["ref"] = kPublishedHeadRef;
    return reply(j);
  }

  Result<net::Reply> catalogue() {
    std::lock_guard lock(mu_);
    XMAP_TRY(refresh());
    return reply(catalogue_json(catalogue_));
  }

  Result<net::Reply> tender(const net::Request& r) {
    auto t0 = std::chrono::steady_clock::now();
    XMAP_ASSIGN(Sample sample, decode_sample(r.body, kMaxSampleNodes));
    std::lock_guard lock(mu_);
    XMAP_TRY(refresh());
    if (!offers_) {
      XMAP_ASSIGN(offers_, OfferMaker::make(repo_, state_));
    }
    XMAP_ASSIGN(TenderReply t, offers_->measure(sample));
    t.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    nlohmann::json j = {{"agent", agent_}, {"offer", t.offer}, {"nodes", t.nodes}, {"localised", t.localised}};
    // Serving what was published, replies are repeatable to the byte: the time taken, which
    // varies from run to run, is left out.
    if (!published_) j["seconds"] = t.seconds;
    return reply(j);
  }

  Result<net::Reply> advisories() {
    std::lock_guard lock(mu_);
    XMAP_ASSIGN(StoredLedger l, load_ledger(repo_, ledger_ref()));
    return reply(advisories_json(agent_, xmap::advisories(l.ledger)));
  }

  Result<net::Reply> advertisements() {
    std::lock_guard lock(mu_);
    XMAP_ASSIGN(StoredLedger l, load_ledger(repo_, ledger_ref()));
    return reply(advertisements_json(agent_, xmap::advertisements(l.ledger, 5)));
  }

  // A buyer says what it bought. Only what this robot sells is recorded: the commit must be one
  // of its product commits (or its branch's) and only nodes that commit's state holds count.
  Result<net::Reply> receipt(const net::Request& r) {
    XMAP_ASSIGN(Receipt rc, parse_receipt(r.body));
    std::lock_guard lock(mu_);
    XMAP_TRY(refresh());
    std::string ref = rc.product.empty() ? "" : std::string(kProductRefs) + product_ref_component(rc.product);
    XMAP_ASSIGN(auto tip, ref.empty() ? Result<std::optional<Oid>>(std::optional<Oid>(head_)) : repo_.read_ref(ref));
    bool ours = false;
    if (tip) {
      auto anc = repo_.is_ancestor(rc.commit, *tip);
      ours = anc.ok() && *anc;
    }
    if (!ours) return Error(Code::not_found, "{} is no commit of what {} sells as '{}'", rc.commit.short_hex(), agent_, rc.product);
    XMAP_ASSIGN(CommitInfo info, repo_.read_commit(rc.commit));
    std::vector<Uuid> sold;
    for (const Uuid& id : rc.nodes) {
      XMAP_ASSIGN(auto live, repo_.entry(info.tree, EntryKind::node, id));
      XMAP_ASSIGN(auto kept, repo_.entry(info.tree, EntryKind::superseded, id));
      if (live || kept) sold.push_back(id);
    }
    if (published_) {  // booked at the next publication, in a fixed order
      XMAP_TRY(journal_sale(repo_, rc.buyer, rc.product, sold));
      return reply({{"agent", agent_}, {"recorded", sold.size()}});
    }
    Signature who{agent_, agent_ + "@xmap", info.committer.time, 0};
    XMAP_ASSIGN(Ledger l, update_ledger(repo_, who, fmt::format("sold {} to {}", rc.product.empty() ? "the map" : rc.product, rc.buyer),
                                        [&](Ledger& ledger) {
                                          ledger.record_sale(rc.buyer, rc.product, sold);
                                          return Status::Ok();
                                        }));
    (void)l;
    return reply({{"agent", agent_}, {"recorded", sold.size()}});
  }

 private:
  static net::Reply reply(const nlohmann::json& j) {
    net::Reply r;
    r.body = net::dump_json(j);
    return r;
  }

  // Advisories and advertisements come from the published ledger when serving what was
  // published: the sales of a round are then told only from the next publication on.
  std::string ledger_ref() const { return published_ ? kPublishedLedgerRef : kLedgerRef; }

  // The commit served: the branch's head, or what was last published.
  Result<Oid> served() const {
    if (!published_) return repo_.head();
    XMAP_ASSIGN(auto p, repo_.read_ref(kPublishedHeadRef));
    if (!p) return Error(Code::not_found, "nothing is published yet (xmap market publish)");
    return *p;
  }

  // Brings the view to the served commit: products republished, the localiser rebuilt lazily.
  Status refresh() {
    // The ref is read afresh; objects that other processes (xmap trade, record) packed since
    // are found because libgit2 rescans the packs on a miss.
    XMAP_ASSIGN(Oid head, served());
    if (head == head_ && have_) return Status::Ok();
    XMAP_ASSIGN(CommitInfo info, repo_.read_commit(head));
    XMAP_ASSIGN(catalogue_, own_catalogue(repo_, *policy_, agent_, head));
    head_ = head;
    state_ = info.tree;
    offers_.reset();
    have_ = true;
    return Status::Ok();
  }

  std::mutex mu_;
  Repository repo_;
  std::string agent_, git_url_;
  std::unique_ptr<ProductPolicy> policy_;
  size_t max_sample_;
  bool published_;
  bool have_ = false;
  Oid head_, state_;
  Catalogue catalogue_;
  std::unique_ptr<OfferMaker> offers_;
};

Status write_ready_file(const std::string& path, const std::string& text) {
  std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    f << text;
    if (!f) return Error(Code::io, "unable to write '{}'", tmp);
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return Error(Code::io, "unable to write '{}': {}", path, ec.message());
  return Status::Ok();
}

int run_serve(Context& ctx, const ServeArgs& a) {
  // HOST:PORT, where port 0 (any free port) is allowed, unlike a peer's address.
  size_t colon = a.listen.rfind(':');
  std::string host = colon == std::string::npos ? a.listen : a.listen.substr(0, colon);
  unsigned port = 0;
  if (colon != std::string::npos) {
    std::string_view digits = std::string_view(a.listen).substr(colon + 1);
    auto [p, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), port);
    if (ec != std::errc() || p != digits.data() + digits.size() || port > 65535)
      return report(ctx, Error(Code::invalid, "--listen '{}' has no valid port", a.listen));
  }
  if (a.git_port < 0 || a.git_port > 65535)
    return report(ctx, Error(Code::invalid, "--git-port {} is not a port", a.git_port));
  if (a.timeout_ms <= 0) return report(ctx, Error(Code::invalid, "--timeout must be positive"));
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  std::string agent = resolve_agent(repo, a.agent);
  if (!valid_agent_name(agent))
    return report(ctx, Error(Code::invalid, "bad agent name '{}' (want [A-Za-z0-9._-]{{1,64}})", agent));
  XMAP_ASSIGN_OR_REPORT(auto policy, repo_product_policy(repo));
  if (a.published) {
    XMAP_ASSIGN_OR_REPORT(auto p, repo.read_ref(kPublishedHeadRef));
    if (!p) return report(ctx, Error(Code::invalid, "--published: nothing is published yet (run xmap market publish)"));
  }
  if (!a.git_url.empty() && a.git_url.rfind("git://", 0) != 0)
    return report(ctx, Error(Code::invalid, "--git-url '{}' is not a git:// URL", a.git_url));
  if (!repo.format().vocabulary)
    return report(ctx, Error(Code::invalid, "this map has no place vocabulary: sellers measure tenders with the "
                                            "localiser (make the map with xmap init --vocabulary)"));

  // Signals are taken by sigwait below, never by a handler thread.
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGINT);
  sigaddset(&stop, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);
  ::signal(SIGPIPE, SIG_IGN);  // a peer that hangs up costs its connection, not the robot

  uint16_t gport = static_cast<uint16_t>(a.git_port);
  if (gport == 0) {
    XMAP_ASSIGN_OR_REPORT(gport, free_port(host));
  }
  XMAP_ASSIGN_OR_REPORT(auto daemon, GitDaemon::start(repo.git_dir(), host, gport, a.log));

  std::shared_ptr<std::ofstream> log;
  if (!a.log.empty()) log = std::make_shared<std::ofstream>(a.log, std::ios::app);
  std::mutex log_mu;
  net::Logger logger = [log, &log_mu, agent](std::string_view line) {
    if (!log) return;
    std::lock_guard lock(log_mu);
    *log << agent << ": " << line << "\n";
    log->flush();
  };
  net::Limits limits;
  limits.max_request_bytes = std::max(a.max_sample, kMaxReceiptBytes) + 65536;
  limits.read_timeout = limits.write_timeout = std::chrono::milliseconds(a.timeout_ms);
  XMAP_ASSIGN_OR_REPORT(auto server, net::Server::listen(host, static_cast<uint16_t>(port), limits, logger));
  const std::string git_url = a.git_url.empty() ? daemon->url : a.git_url;
  auto robot = std::make_shared<Robot>(std::move(repo), agent, git_url, std::move(policy), a.max_sample, a.published);
  server->handle("GET", kPathHello, 0, [robot](const net::Request&) { return robot->hello(); });
  server->handle("GET", kPathCatalogue, 0, [robot](const net::Request&) { return robot->catalogue(); });
  server->handle("POST", kPathTender, a.max_sample, [robot](const net::Request& r) { return robot->tender(r); });
  server->handle("GET", kPathAdvisories, 0, [robot](const net::Request&) { return robot->advisories(); });
  server->handle("GET", kPathAdvertisements, 0, [robot](const net::Request&) { return robot->advertisements(); });
  server->handle("POST", kPathReceipt, kMaxReceiptBytes, [robot](const net::Request& r) { return robot->receipt(r); });
  if (Status s = server->start(); !s.ok()) return report(ctx, s);

  nlohmann::json ready = {{"agent", agent},
                          {"market", fmt::format("http://{}:{}", host, server->port())},
                          {"git", git_url},
                          {"daemon", daemon->url},
                          {"pid", ::getpid()}};
  std::string line = ready.dump() + "\n";
  *ctx.out << line << std::flush;
  if (!a.ready_file.empty())
    if (Status s = write_ready_file(a.ready_file, line); !s.ok()) return report(ctx, s);

  int sig = 0;
  sigwait(&stop, &sig);
  server->stop();
  // What the robot served, for the operator (and the fleet's CPU-per-state figures).
  nlohmann::json counters = nlohmann::json::object();
  for (const auto& [path, c] : server->counters())
    counters[path] = {{"requests", c.requests}, {"refused", c.refused}, {"bytes_in", c.bytes_in},
                      {"bytes_out", c.bytes_out}, {"cpu_seconds", c.cpu_seconds}};
  logger(fmt::format("stopping on signal {}: {}", sig, counters.dump()));
  if (!a.ready_file.empty()) {
    std::error_code ec;
    std::filesystem::remove(a.ready_file, ec);
  }
  return kExitOk;
}

}  // namespace

void setup_serve(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<ServeArgs>();
  CLI::App* cmd = app.add_subcommand("serve", "Serve this robot's map and market endpoint to peers");
  cmd->add_option("--listen", a->listen, "HOST:PORT of the market endpoint (port 0: any free port)");
  cmd->add_option("--git-port", a->git_port, "Port of git daemon on the same host (0: any free port)");
  cmd->add_option("--ready-file", a->ready_file, "Write the ready line to this file once serving");
  cmd->add_option("--agent", a->agent, "This robot's name (default: xmap.agent)");
  cmd->add_option("--log", a->log, "Append refusals and git daemon's messages to this file");
  cmd->add_option("--timeout", a->timeout_ms, "Milliseconds a peer may keep the endpoint waiting");
  cmd->add_option("--max-sample", a->max_sample, "Largest sample accepted for a tender, in bytes");
  cmd->add_flag("--published", a->published, "Serve what xmap market publish froze, not the live branch");
  cmd->add_option("--git-url", a->git_url, "The git URL told to peers (e.g. a proxy's; default: git daemon's)");
  cmd->callback([a, &ctx] { ctx.exit_code = run_serve(ctx, *a); });
}

}  // namespace xmap::cli
