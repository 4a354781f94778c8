// xmap fsck: the integrity battery on a state.
#include "common.h"
#include "signing.h"
#include "xmap/merge/fsck.h"

namespace xmap::cli {
namespace {

struct FsckArgs {
  std::string rev;
  bool json = false;
};

int run_fsck(Context& ctx, const FsckArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(Oid c, resolve_rev(repo, a.rev));
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(c));
  XMAP_ASSIGN_OR_REPORT(FsckReport r, fsck_state(repo, info.tree));
  // A repository that takes signed patches only checks the signatures too: of the commit named,
  // or of HEAD's whole history.
  XMAP_ASSIGN_OR_REPORT(CommitCheck check, signature_check(ctx, repo));
  if (check) {
    std::vector<Oid> commits{c};
    if (a.rev.empty()) {
      XMAP_ASSIGN_OR_REPORT(commits, repo.commits_between(c, std::nullopt));
    }
    for (const Oid& k : commits)
      if (Status s = check(repo, k); !s.ok()) r.problems.push_back({"bad-signature", k.hex(), s.message()});
  }
  if (a.json) {
    nlohmann::json problems = nlohmann::json::array();
    for (const auto& p : r.problems) problems.push_back({{"id", p.id}, {"object", p.object}, {"message", p.message}});
    nlohmann::json j = {{"ok", r.ok()}, {"problems", problems}, {"components", r.components}, {"frontier_edges", r.frontier_edges}};
    *ctx.out << j.dump() << "\n";
  } else {
    for (const auto& p : r.problems) *ctx.out << p.id << " " << p.object << ": " << p.message << "\n";
    if (r.frontier_edges) *ctx.out << "frontier " << r.frontier_edges << "\n";
    *ctx.out << "components " << r.components << "\n";
  }
  return r.ok() ? kExitOk : kExitRefused;
}

}  // namespace

void setup_fsck(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<FsckArgs>();
  CLI::App* cmd = app.add_subcommand("fsck", "Check the integrity of a map state");
  cmd->add_option("REV", a->rev, "Revision (default HEAD)");
  cmd->add_flag("--json", a->json, "Print JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_fsck(ctx, *a); });
}

}  // namespace xmap::cli
