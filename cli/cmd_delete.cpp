// xmap delete: one patch that tombstones nodes.
#include "common.h"

namespace xmap::cli {
namespace {

struct DeleteArgs {
  std::vector<std::string> ids;
  std::string message;
  std::string agent;
  bool json = false;
};

int run_delete(Context& ctx, const DeleteArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(PatchOptions opts, patch_options(ctx, repo, a.agent, a.message));
  PatchInput patch;
  for (size_t i = 0; i < a.ids.size(); ++i) {
    auto id = Uuid::parse(a.ids[i]);
    if (!id) return report(ctx, Error(Code::invalid, "bad uuid '{}'", a.ids[i]));
    for (const auto& d : patch.deletes)
      if (d.id == *id) return report(ctx, Error(Code::invalid, "uuid {} given twice", a.ids[i]));
    patch.deletes.push_back({*id, i + 1});
  }
  if (opts.subject.empty()) opts.subject = fmt::format("delete {} node{}", a.ids.size(), a.ids.size() == 1 ? "" : "s");
  XMAP_ASSIGN_OR_REPORT(PatchResult r, record_patch(repo, patch, "argument", opts));
  print_patch_result(ctx, r, a.json);
  return kExitOk;
}

}  // namespace

void setup_delete(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<DeleteArgs>();
  CLI::App* cmd = app.add_subcommand("delete", "Delete nodes (tombstone them) in one patch");
  cmd->add_option("UUID", a->ids, "Nodes to delete")->required();
  cmd->add_option("-m,--message", a->message, "Subject of the patch");
  cmd->add_option("--agent", a->agent, "Recording agent");
  cmd->add_flag("--json", a->json, "Print the result as JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_delete(ctx, *a); });
}

}  // namespace xmap::cli
