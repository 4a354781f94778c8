// xmap state: print the state id (the tree oid) of a revision.
#include "common.h"

namespace xmap::cli {
namespace {

struct StateArgs {
  std::string rev;
};

int run_state(Context& ctx, const StateArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(Oid c, resolve_rev(repo, a.rev));
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(c));
  *ctx.out << info.tree.hex() << "\n";
  return kExitOk;
}

}  // namespace

void setup_state(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<StateArgs>();
  CLI::App* cmd = app.add_subcommand("state", "Print the state id of a revision");
  cmd->add_option("REV", a->rev, "Revision (default HEAD)");
  cmd->callback([a, &ctx] { ctx.exit_code = run_state(ctx, *a); });
}

}  // namespace xmap::cli
