// xmap clone: a new repository holding a peer's verified history.
#include <filesystem>

#include "transfer.h"

namespace xmap::cli {
namespace {

struct CloneArgs {
  std::string url, dir;
  bool quiet = false, json = false;
};

int run_clone(Context& ctx, const CloneArgs& a) {
  std::string dir = std::filesystem::absolute(a.dir).lexically_normal().string();
  auto r = clone_verified(a.url, dir, "origin", transfer_options(ctx, a.quiet));
  if (!r.ok()) {
    // An existing target is the caller's mistake, as for init.
    if (r.status().code() == Code::conflict) return report(ctx, Status(Code::io, r.status().message()));
    return report(ctx, r.status());
  }
  if (a.json) *ctx.out << fetch_json(*r).dump() << "\n";
  else if (!a.quiet) *ctx.err << fmt::format("Cloned into {} ({} commits, {} objects, {} bytes)\n", dir, r->commits, r->objects, r->bytes);
  return kExitOk;
}

}  // namespace

void setup_clone(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<CloneArgs>();
  CLI::App* cmd = app.add_subcommand("clone", "Clone a peer's map into a new bare repository");
  cmd->add_option("URL", a->url, "Path, file://, git:// or ssh URL")->required();
  cmd->add_option("DIR", a->dir, "Where to create the repository")->required();
  cmd->add_flag("-q,--quiet", a->quiet, "No progress or summary");
  cmd->add_flag("--json", a->json, "Report commits, objects and bytes as JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_clone(ctx, *a); });
}

}  // namespace xmap::cli
