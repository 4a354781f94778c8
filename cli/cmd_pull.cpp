// xmap pull: fetch from a peer, then merge its HEAD branch.
#include "transfer.h"
#include "signing.h"
#include "vision.h"
#include "xmap/merge/merge.h"

namespace xmap::cli {

nlohmann::json merge_json(const MergeResult& r);
void print_merge(Context& ctx, const MergeResult& r, bool json);
Result<MergePolicy> parse_policy(const std::string& s);

namespace {

struct PullArgs {
  std::string remote;
  std::string policy = "match";
  std::string choice;
  std::string agent;
  bool quiet = false, json = false;
};

int run_pull(Context& ctx, const PullArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(MergePolicy policy, parse_policy(a.policy));
  MergeOptions o;
  o.policy = policy;
  if (!a.choice.empty()) o.choice = parse_choice(a.choice);
  if (Status s = check_choice(repo, o.choice); !s.ok()) return report(ctx, s);  // before any fetch
  XMAP_ASSIGN_OR_REPORT(o.commit, patch_options(ctx, repo, a.agent, ""));
  XMAP_ASSIGN_OR_REPORT(std::string url, remote_url(repo.git_dir(), a.remote));
  XMAP_ASSIGN_OR_REPORT(bool configured, is_remote(repo.git_dir(), a.remote));
  std::string tracking = configured ? a.remote : "";  // a path or URL: FETCH_HEAD only
  FetchOptions options = transfer_options(ctx, a.quiet);
  if (Status s = add_signature_check(ctx, repo, options); !s.ok()) return report(ctx, s);
  XMAP_ASSIGN_OR_REPORT(FetchReport f, fetch_verified(repo.git_dir(), repo.format(), url, tracking, options));
  Oid theirs;
  for (const auto& [b, id] : f.branches)
    if (b == f.head_branch) theirs = id;
  o.theirs_name = configured ? a.remote + "/" + f.head_branch : url;
  // Reopen: the fetched objects arrived in packs this handle has not seen.
  XMAP_ASSIGN_OR_REPORT(Repository fresh, open_repository(ctx));
  // What an earlier fetch brought unchecked is checked now; the fetch's own commits once only.
  XMAP_ASSIGN_OR_REPORT(Oid ours, fresh.head());
  if (Status s = check_commits(fresh, options.check_commit, theirs, ours); !s.ok()) return report(ctx, s);
  XMAP_ASSIGN_OR_REPORT(std::unique_ptr<Matcher> matcher, repo_matcher(fresh));
  o.matcher = matcher.get();
  XMAP_ASSIGN_OR_REPORT(MergeResult m, merge_into_head(fresh, theirs, o));
  if (a.json) {
    auto j = merge_json(m);
    j["fetch"] = fetch_json(f);
    *ctx.out << j.dump() << "\n";
  } else {
    if (!a.quiet) print_fetch(ctx, configured ? a.remote : "FETCH_HEAD", f);
    print_merge(ctx, m, false);
  }
  return kExitOk;
}

}  // namespace

void setup_pull(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<PullArgs>();
  CLI::App* cmd = app.add_subcommand("pull", "Fetch from a peer and merge its map");
  cmd->add_option("REMOTE", a->remote, "A configured peer, a path or a URL")->required();
  cmd->add_option("--policy", a->policy, "match (Γ_M, default) or union (Γ∪)")
      ->check(CLI::IsMember({"union", "match"}));
  cmd->add_option("--choice", a->choice,
                  "Γ_M's choice policy; must be the map's (xmap init --choice), which is the default")
      ->check(CLI::IsMember({"inliers", "appearance", "memory"}));
  cmd->add_option("--agent", a->agent, "Agent recorded on the merge commit");
  cmd->add_flag("-q,--quiet", a->quiet, "No progress or summary");
  cmd->add_flag("--json", a->json, "Report the fetch and the merge as JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_pull(ctx, *a); });
}

}  // namespace xmap::cli
