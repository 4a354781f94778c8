// xmap merge: merge another state's history into the current branch.
#include "common.h"
#include "xmap/merge/merge.h"

namespace xmap::cli {

nlohmann::json merge_json(const MergeResult& r) {
  const char* kind = r.kind == MergeResult::Kind::up_to_date     ? "up-to-date"
                     : r.kind == MergeResult::Kind::fast_forward ? "fast-forward"
                                                                 : "merged";
  return {{"kind", kind},
          {"commit", r.head.id.hex()},
          {"state", r.head.tree.hex()},
          {"inserted", r.stats.inserted},
          {"deleted", r.stats.deleted}};
}

void print_merge(Context& ctx, const MergeResult& r, bool json) {
  if (json) {
    *ctx.out << merge_json(r).dump() << "\n";
    return;
  }
  switch (r.kind) {
    case MergeResult::Kind::up_to_date: *ctx.out << "Already up to date.\n"; break;
    case MergeResult::Kind::fast_forward:
      *ctx.out << fmt::format("fast-forward to {} state {}\n", r.head.id.short_hex(), r.head.tree.short_hex());
      break;
    case MergeResult::Kind::merged:
      *ctx.out << fmt::format("merged {} state {}: {} inserted, {} deleted\n", r.head.id.short_hex(),
                              r.head.tree.short_hex(), r.stats.inserted, r.stats.deleted);
      break;
  }
}

Result<MergePolicy> parse_policy(const std::string& s) {
  if (s == "union") return MergePolicy::union_;
  if (s == "match") return MergePolicy::match;
  return Error(Code::invalid, "unknown merge policy '{}'", s);
}

namespace {

struct MergeArgs {
  std::string rev;
  std::string policy = "union";
  std::string agent;
  bool json = false;
};

int run_merge(Context& ctx, const MergeArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(MergePolicy policy, parse_policy(a.policy));
  XMAP_ASSIGN_OR_REPORT(Oid theirs, resolve_rev(repo, a.rev));
  MergeOptions o;
  o.policy = policy;
  o.theirs_name = a.rev;
  XMAP_ASSIGN_OR_REPORT(o.commit, patch_options(ctx, repo, a.agent, ""));
  XMAP_ASSIGN_OR_REPORT(MergeResult r, merge_into_head(repo, theirs, o));
  print_merge(ctx, r, a.json);
  return kExitOk;
}

}  // namespace

void setup_merge(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<MergeArgs>();
  CLI::App* cmd = app.add_subcommand("merge", "Merge another state into the current branch");
  cmd->add_option("REV", a->rev, "The commit to merge (git revision syntax)")->required();
  cmd->add_option("--policy", a->policy, "union (default; match arrives with the localiser)")
      ->check(CLI::IsMember({"union", "match"}));
  cmd->add_option("--agent", a->agent, "Agent recorded on the merge commit");
  cmd->add_flag("--json", a->json, "Print the result as JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_merge(ctx, *a); });
}

}  // namespace xmap::cli
