#include "common.h"

#include <charconv>
#include <ctime>
#include <filesystem>

#include "signing.h"
#include "xmap/storage/writer_lock.h"
#include "xmap/model/codec.h"

namespace xmap::cli {

int report(Context& ctx, const Status& status) {
  if (status.ok()) return kExitOk;
  switch (status.code()) {
    case Code::invalid:
    case Code::conflict:
    case Code::not_fast_forward:
    case Code::locked:
      *ctx.err << "error: " << status.message() << "\n";
      return kExitRefused;
    default:
      *ctx.err << "fatal: " << status.message() << "\n";
      return kExitFatal;
  }
}

Result<Repository> open_repository(Context& ctx) {
  std::error_code ec;
  std::string here = std::filesystem::current_path(ec).string();
  // Inside a pre-receive hook git keeps the pushed objects in a quarantine that only its
  // environment variables reveal.
  bool in_hook = ctx.getenv("GIT_QUARANTINE_PATH") != nullptr && ctx.getenv("GIT_DIR") != nullptr;
  XMAP_ASSIGN(Repository repo, Repository::open(ec ? "." : here, in_hook));
  // Reopened inside a command that writes (to see fetched packs): it signs as the first did.
  if (WriterLock::held(repo.git_dir())) XMAP_TRY(configure_signer(ctx, repo));
  return repo;
}

Result<Repository> open_repository_for_write(Context& ctx) {
  XMAP_ASSIGN(Repository repo, open_repository(ctx));
  std::string t = repo.config_string("xmap.lockTimeout");
  double seconds = 60;
  if (!t.empty()) {
    auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), seconds);
    if (ec != std::errc() || p != t.data() + t.size() || !(seconds >= 0) || seconds > 86400)
      return Error(Code::invalid, "xmap.lockTimeout must be seconds from 0 to 86400, not '{}'", t);
  }
  std::vector<std::string> removed;
  XMAP_TRY(repo.lock_writers(std::chrono::milliseconds(int64_t(seconds * 1000)), &removed));
  for (const std::string& f : removed)
    *ctx.err << "warning: removed '" << f << "', left behind by an xmap process killed while it wrote\n";
  XMAP_TRY(configure_signer(ctx, repo));
  return repo;
}

std::string resolve_agent(const Repository& repo, const std::string& flag) {
  if (!flag.empty()) return flag;
  std::string a = repo.config_string("xmap.agent");
  if (!a.empty()) return a;
  a = repo.config_string("user.name");
  if (valid_agent_name(a)) return a;
  return "anonymous";
}

Result<std::pair<int64_t, int>> commit_time(Context& ctx) {
  for (const char* var : {"GIT_COMMITTER_DATE", "GIT_AUTHOR_DATE"}) {
    const char* v = ctx.getenv(var);
    if (!v || !*v) continue;
    std::string_view s(v);
    int64_t secs = 0;
    int off = 0;
    bool ok = s.size() > 1 && s[0] == '@';
    size_t sp = s.find(' ');
    if (ok) {
      auto num = s.substr(1, sp == std::string_view::npos ? s.npos : sp - 1);
      auto [p, ec] = std::from_chars(num.data(), num.data() + num.size(), secs);
      ok = ec == std::errc() && p == num.data() + num.size() && secs >= 0;
    }
    if (ok && sp != std::string_view::npos) {
      auto z = s.substr(sp + 1);
      ok = z.size() == 5 && (z[0] == '+' || z[0] == '-');
      int hhmm = 0;
      if (ok) {
        auto [p, ec] = std::from_chars(z.data() + 1, z.data() + 5, hhmm);
        ok = ec == std::errc() && p == z.data() + 5 && hhmm % 100 < 60;
      }
      off = (hhmm / 100 * 60 + hhmm % 100) * (z[0] == '-' ? -1 : 1);
    }
    if (!ok) return Error(Code::invalid, "{} must look like '@SECONDS +HHMM' (SECONDS >= 0), not '{}'", var, v);
    return std::pair<int64_t, int>(secs, off);
  }
  std::time_t now = std::time(nullptr);
  std::tm tm{};
  localtime_r(&now, &tm);
  return std::pair<int64_t, int>(int64_t(now), int(tm.tm_gmtoff / 60));
}

Result<PatchOptions> patch_options(Context& ctx, const Repository& repo, const std::string& agent,
                                   const std::string& message) {
  PatchOptions o;
  o.agent = resolve_agent(repo, agent);
  if (!valid_agent_name(o.agent))
    return Error(Code::invalid, "bad agent name '{}' (want [A-Za-z0-9._-]{{1,64}})", o.agent);
  o.subject = message;
  XMAP_ASSIGN(auto t, commit_time(ctx));
  o.time = t.first;
  o.offset_minutes = t.second;
  return o;
}

void print_patch_result(Context& ctx, const PatchResult& r, bool json) {
  if (json) {
    nlohmann::json j = {{"commit", r.commit.id.hex()},
                        {"state", r.commit.tree.hex()},
                        {"inserted", r.inserted},
                        {"deleted", r.deleted}};
    *ctx.out << j.dump() << "\n";
  } else {
    *ctx.out << fmt::format("recorded {} state {}: {} inserted, {} deleted\n", r.commit.id.short_hex(),
                            r.commit.tree.short_hex(), r.inserted, r.deleted);
  }
}

std::string format_date(int64_t time, int offset_minutes) {
  std::time_t t = static_cast<std::time_t>(time + int64_t(offset_minutes) * 60);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::strftime(buf, sizeof buf, "%a %b %e %H:%M:%S %Y", &tm);
  std::string s(buf);
  // git prints the day without padding: "Jan 1", not "Jan  1".
  if (auto p = s.find("  "); p != std::string::npos) s.erase(p, 1);
  int off = std::abs(offset_minutes);
  return fmt::format("{} {}{:02}{:02}", s, offset_minutes < 0 ? '-' : '+', off / 60, off % 60);
}

Result<Oid> resolve_rev(const Repository& repo, const std::string& rev) {
  return repo.resolve(rev.empty() ? "HEAD" : rev);
}

nlohmann::json commit_json(const CommitInfo& c) {
  nlohmann::json parents = nlohmann::json::array();
  for (const Oid& p : c.parents) parents.push_back(p.hex());
  auto count = [&](const char* key) -> nlohmann::json {
    std::string v = c.trailer(key);
    if (v.empty()) return 0;
    return std::stoull(v);
  };
  std::string agent = c.trailer("Xmap-Agent");
  return {{"commit", c.id.hex()},
          {"parents", parents},
          {"state", c.tree.hex()},
          {"agent", agent.empty() ? c.author.name : agent},
          {"time", c.committer.time},
          {"message", c.message},
          {"inserted", count("Xmap-Inserted")},
          {"deleted", count("Xmap-Deleted")}};
}

}  // namespace xmap::cli
