// xmap merge: merge another state's history into the current branch.
#include "common.h"
#include "signing.h"
#include "vision.h"
#include "xmap/merge/merge.h"

namespace xmap::cli {

nlohmann::json merge_json(const MergeResult& r) {
  const char* kind = r.kind == MergeResult::Kind::up_to_date     ? "up-to-date"
                     : r.kind == MergeResult::Kind::fast_forward ? "fast-forward"
                                                                 : "merged";
  nlohmann::json j = {{"kind", kind},
                      {"commit", r.head.id.hex()},
                      {"state", r.head.tree.hex()},
                      {"inserted", r.stats.inserted},
                      {"deleted", r.stats.deleted},
                      {"compared", r.stats.compared},
                      {"candidates", r.stats.candidates},
                      {"matched", r.stats.matched},
                      {"superseded", r.stats.superseded},
                      {"revived", r.stats.revived},
                      {"match_seconds", r.stats.match_seconds}};
  j["matches"] = nlohmann::json::array();
  for (const MatchDecision& m : r.matches)
    j["matches"].push_back({{"ours", m.ours.to_string()}, {"theirs", m.theirs.to_string()},
                            {"score", m.score}, {"inliers", m.inliers}});
  j["superseded_nodes"] = nlohmann::json::array();
  j["revived_nodes"] = nlohmann::json::array();
  for (const Decision& d : r.decisions) {
    if (d.by) j["superseded_nodes"].push_back({{"node", d.id.to_string()}, {"by", d.by->to_string()}});
    else j["revived_nodes"].push_back(d.id.to_string());
  }
  return j;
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
      *ctx.out << fmt::format("merged {} state {}: {} inserted, {} deleted", r.head.id.short_hex(),
                              r.head.tree.short_hex(), r.stats.inserted, r.stats.deleted);
      // Decisions also change without the localiser (path memory re-ranks a matched pair).
      if (r.stats.compared || r.stats.superseded || r.stats.revived)
        *ctx.out << fmt::format("; {} pairs matched, {} superseded", r.stats.matched, r.stats.superseded);
      if (r.stats.revived) *ctx.out << fmt::format(", {} revived", r.stats.revived);
      *ctx.out << "\n";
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
  std::string policy = "match";
  std::string choice;
  std::string agent;
  bool json = false;
};

int run_merge(Context& ctx, const MergeArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(MergePolicy policy, parse_policy(a.policy));
  XMAP_ASSIGN_OR_REPORT(Oid theirs, resolve_rev(repo, a.rev));
  XMAP_ASSIGN_OR_REPORT(CommitCheck check, signature_check(ctx, repo));
  XMAP_ASSIGN_OR_REPORT(Oid ours, repo.head());
  if (Status s = check_commits(repo, check, theirs, ours); !s.ok()) return report(ctx, s);
  MergeOptions o;
  o.policy = policy;
  if (!a.choice.empty()) o.choice = parse_choice(a.choice);
  o.theirs_name = a.rev;
  XMAP_ASSIGN_OR_REPORT(o.commit, patch_options(ctx, repo, a.agent, ""));
  XMAP_ASSIGN_OR_REPORT(std::unique_ptr<Matcher> matcher, repo_matcher(repo));
  o.matcher = matcher.get();
  XMAP_ASSIGN_OR_REPORT(MergeResult r, merge_into_head(repo, theirs, o));
  print_merge(ctx, r, a.json);
  return kExitOk;
}

}  // namespace

void setup_merge(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<MergeArgs>();
  CLI::App* cmd = app.add_subcommand("merge", "Merge another state into the current branch");
  cmd->add_option("REV", a->rev, "The commit to merge (git revision syntax)")->required();
  cmd->add_option("--policy", a->policy, "match (Γ_M, default) or union (Γ∪)")
      ->check(CLI::IsMember({"union", "match"}));
  cmd->add_option("--choice", a->choice,
                  "Γ_M's choice policy; must be the map's (xmap init --choice), which is the default")
      ->check(CLI::IsMember({"inliers", "appearance", "memory"}));
  cmd->add_option("--agent", a->agent, "Agent recorded on the merge commit");
  cmd->add_flag("--json", a->json, "Print the result as JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_merge(ctx, *a); });
}

}  // namespace xmap::cli
