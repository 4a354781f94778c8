// xmap stats: counts of a state, from its summary (O(1)).
#include "common.h"

namespace xmap::cli {
namespace {

struct StatsArgs {
  std::string rev;
  bool json = false;
};

int run_stats(Context& ctx, const StatsArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(Oid c, resolve_rev(repo, a.rev));
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(c));
  XMAP_ASSIGN_OR_REPORT(Summary s, repo.summary(info.tree));
  if (a.json) {
    nlohmann::json j = {{"state", info.tree.hex()}, {"nodes", s.nodes}, {"edges", s.edges},
                        {"tombstones", s.tombstones}, {"bytes", s.bytes}};
    *ctx.out << j.dump() << "\n";
  } else {
    *ctx.out << fmt::format("state {}\nnodes {}\nedges {}\ntombstones {}\nbytes {}\n", info.tree.hex(), s.nodes,
                            s.edges, s.tombstones, s.bytes);
  }
  return kExitOk;
}

}  // namespace

void setup_stats(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<StatsArgs>();
  CLI::App* cmd = app.add_subcommand("stats", "Print the counts of a state");
  cmd->add_option("REV", a->rev, "Revision (default HEAD)");
  cmd->add_flag("--json", a->json, "Print JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_stats(ctx, *a); });
}

}  // namespace xmap::cli
