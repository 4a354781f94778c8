// xmap log: the history of patches.
#include <limits>

#include "common.h"

namespace xmap::cli {
namespace {

struct LogArgs {
  std::string rev;
  size_t limit = std::numeric_limits<size_t>::max();
  bool oneline = false;
  bool json = false;
};

}  // namespace

std::string subject_of(const std::string& message) { return message.substr(0, message.find('\n')); }

void print_commit(Context& ctx, const CommitInfo& c) {
  std::string agent = c.trailer("Xmap-Agent");
  *ctx.out << "commit " << c.id.hex() << "\n";
  if (c.parents.size() > 1) {
    *ctx.out << "Merge:";
    for (const Oid& p : c.parents) *ctx.out << " " << p.short_hex(7);
    *ctx.out << "\n";
  }
  *ctx.out << "Agent:  " << (agent.empty() ? c.author.name : agent) << "\n";
  *ctx.out << "Date:   " << format_date(c.committer.time, c.committer.offset_minutes) << "\n\n";
  // The message without its trailers, indented as git does, then what the patch did.
  std::string body = c.message;
  size_t trailers = body.find("\nXmap-");
  if (trailers != std::string::npos) body.erase(trailers);
  while (!body.empty() && body.back() == '\n') body.pop_back();
  size_t pos = 0;
  while (pos <= body.size()) {
    size_t nl = body.find('\n', pos);
    if (nl == std::string::npos) nl = body.size();
    std::string line = body.substr(pos, nl - pos);
    *ctx.out << (line.empty() ? "" : "    ") << line << "\n";
    pos = nl + 1;
  }
  std::string ins = c.trailer("Xmap-Inserted"), del = c.trailer("Xmap-Deleted");
  if (!ins.empty() || !del.empty())
    *ctx.out << "\n    " << (ins.empty() ? "0" : ins) << " inserted, " << (del.empty() ? "0" : del) << " deleted\n";
}

namespace {

int run_log(Context& ctx, const LogArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(Oid from, resolve_rev(repo, a.rev));
  XMAP_ASSIGN_OR_REPORT(std::vector<Oid> commits, repo.history(from, a.limit));
  nlohmann::json all = nlohmann::json::array();
  bool first = true;
  for (const Oid& id : commits) {
    XMAP_ASSIGN_OR_REPORT(CommitInfo c, repo.read_commit(id));
    if (a.json) {
      all.push_back(commit_json(c));
    } else if (a.oneline) {
      *ctx.out << c.id.short_hex() << " " << subject_of(c.message) << "\n";
    } else {
      if (!first) *ctx.out << "\n";
      print_commit(ctx, c);
    }
    first = false;
  }
  if (a.json) *ctx.out << all.dump() << "\n";
  return kExitOk;
}

}  // namespace

void setup_log(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<LogArgs>();
  CLI::App* cmd = app.add_subcommand("log", "Show the history of patches");
  cmd->add_option("REV", a->rev, "Where to start (default HEAD)");
  cmd->add_option("-n,--max-count", a->limit, "Show at most N patches")
      ->check(CLI::Validator([](std::string& v) { return v.rfind('-', 0) == 0 ? "N must not be negative" : ""; },
                             "N", "non-negative"));
  cmd->add_flag("--oneline", a->oneline, "One line per patch");
  cmd->add_flag("--json", a->json, "Print a JSON array");
  cmd->callback([a, &ctx] { ctx.exit_code = run_log(ctx, *a); });
}

}  // namespace xmap::cli
