// xmap diff: the node-level difference between two states.
#include "common.h"
#include "xmap/merge/diff.h"

namespace xmap::cli {

nlohmann::json diff_json(const NodeDiff& d) {
  nlohmann::json ins = nlohmann::json::array(), del = nlohmann::json::array(), sup = nlohmann::json::array();
  for (const Uuid& u : d.inserted) ins.push_back(u.to_string());
  for (const Uuid& u : d.deleted) del.push_back(u.to_string());
  for (const auto& s : d.superseded) sup.push_back({{"node", s.node.to_string()}, {"by", s.by.to_string()}});
  return {{"inserted", ins}, {"deleted", del}, {"superseded", sup}};
}

void print_diff(Context& ctx, const NodeDiff& d, bool stat) {
  if (stat) {
    *ctx.out << fmt::format("{} inserted, {} deleted, {} superseded\n", d.inserted.size(), d.deleted.size(),
                            d.superseded.size());
    return;
  }
  for (const Uuid& u : d.inserted) *ctx.out << "+ " << u.to_string() << "\n";
  for (const Uuid& u : d.deleted) *ctx.out << "- " << u.to_string() << "\n";
  for (const auto& s : d.superseded) *ctx.out << "~ " << s.node.to_string() << " " << s.by.to_string() << "\n";
}

namespace {

struct DiffArgs {
  std::string a, b;
  bool stat = false;
  bool json = false;
};

int run_diff(Context& ctx, const DiffArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(Oid ca, resolve_rev(repo, a.a));
  XMAP_ASSIGN_OR_REPORT(Oid cb, resolve_rev(repo, a.b));
  XMAP_ASSIGN_OR_REPORT(CommitInfo ia, repo.read_commit(ca));
  XMAP_ASSIGN_OR_REPORT(CommitInfo ib, repo.read_commit(cb));
  XMAP_ASSIGN_OR_REPORT(NodeDiff d, diff_states(repo, ia.tree, ib.tree));
  if (a.json) *ctx.out << diff_json(d).dump() << "\n";
  else print_diff(ctx, d, a.stat);
  return kExitOk;
}

}  // namespace

void setup_diff(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<DiffArgs>();
  CLI::App* cmd = app.add_subcommand("diff", "Show the node-level difference between two states");
  cmd->add_option("REV1", a->a, "The old state")->required();
  cmd->add_option("REV2", a->b, "The new state")->required();
  cmd->add_flag("--stat", a->stat, "Only the counts");
  cmd->add_flag("--json", a->json, "Print JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_diff(ctx, *a); });
}

}  // namespace xmap::cli
