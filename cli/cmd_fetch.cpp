// xmap fetch: receive a peer's patches into quarantine, verify them, then take them in.
#include "transfer.h"
#include "signing.h"

namespace xmap::cli {
namespace {

struct FetchArgs {
  std::string remote;
  bool quiet = false, json = false;
};

int run_fetch(Context& ctx, const FetchArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(std::string url, remote_url(repo.git_dir(), a.remote));
  XMAP_ASSIGN_OR_REPORT(bool configured, is_remote(repo.git_dir(), a.remote));
  std::string tracking = configured ? a.remote : "";  // a path or URL: FETCH_HEAD only
  FetchOptions options = transfer_options(ctx, a.quiet);
  if (Status s = add_signature_check(ctx, repo, options); !s.ok()) return report(ctx, s);
  XMAP_ASSIGN_OR_REPORT(FetchReport r, fetch_verified(repo.git_dir(), repo.format(), url, tracking, options));
  if (a.json) *ctx.out << fetch_json(r).dump() << "\n";
  else if (!a.quiet) print_fetch(ctx, configured ? a.remote : "FETCH_HEAD", r);
  return kExitOk;
}

}  // namespace

void setup_fetch(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<FetchArgs>();
  CLI::App* cmd = app.add_subcommand("fetch", "Fetch and verify a peer's patches");
  cmd->add_option("REMOTE", a->remote, "A configured peer (xmap remote add)")->required();
  cmd->add_flag("-q,--quiet", a->quiet, "No progress or summary");
  cmd->add_flag("--json", a->json, "Report branches, commits, objects and bytes as JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_fetch(ctx, *a); });
}

}  // namespace xmap::cli
