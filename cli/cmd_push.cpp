// xmap push: send the current branch to a peer (never forced).
#include "transfer.h"

namespace xmap::cli {
namespace {

struct PushArgs {
  std::string remote;
  bool quiet = false;
};

int run_push(Context& ctx, const PushArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(std::string url, remote_url(repo.git_dir(), a.remote));
  Status s = push_branch(repo.git_dir(), url, "main", transfer_options(ctx, a.quiet));
  if (s.ok() && !a.quiet) *ctx.err << "pushed main to " << a.remote << "\n";
  return report(ctx, s);
}

}  // namespace

void setup_push(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<PushArgs>();
  CLI::App* cmd = app.add_subcommand("push", "Push main to a peer (fast-forward only)");
  cmd->add_option("REMOTE", a->remote, "A configured peer, a path or a URL")->required();
  cmd->add_flag("-q,--quiet", a->quiet, "No progress or summary");
  cmd->callback([a, &ctx] { ctx.exit_code = run_push(ctx, *a); });
}

}  // namespace xmap::cli
