// xmap revert: the inverse of a patch, as a new patch.
#include "common.h"
#include "xmap/merge/revert.h"

namespace xmap::cli {
namespace {

struct RevertArgs {
  std::string rev;
  std::string message;
  std::string agent;
  bool json = false;
};

int run_revert(Context& ctx, const RevertArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(PatchOptions opts, patch_options(ctx, repo, a.agent, a.message));
  XMAP_ASSIGN_OR_REPORT(Oid commit, resolve_rev(repo, a.rev));
  XMAP_ASSIGN_OR_REPORT(PatchResult r, revert_patch(repo, commit, opts));
  print_patch_result(ctx, r, a.json);
  return kExitOk;
}

}  // namespace

void setup_revert(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<RevertArgs>();
  CLI::App* cmd = app.add_subcommand("revert", "Delete the nodes a patch inserted, in a new patch");
  cmd->add_option("REV", a->rev, "The patch to invert")->required();
  cmd->add_option("-m,--message", a->message, "Subject of the new patch");
  cmd->add_option("--agent", a->agent, "Recording agent");
  cmd->add_flag("--json", a->json, "Print the result as JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_revert(ctx, *a); });
}

}  // namespace xmap::cli
