// xmap init: create a bare xmap repository with the canonical root commit.
#include <filesystem>

#include "common.h"
#include "vision.h"

namespace xmap::cli {
namespace {

struct InitArgs {
  std::string dir = ".";
  int fanout = 2;
  std::string choice = "inliers";
  std::string agent;
  std::string vocabulary = "default";
  uint32_t features = 1000;
};

int run_init(Context& ctx, const InitArgs& a) {
  std::filesystem::path path = std::filesystem::absolute(a.dir).lexically_normal();
  InitOptions opts;
  opts.format.fanout = a.fanout;
  opts.format.choice = *parse_choice(a.choice);
  opts.agent = a.agent;
  if (a.vocabulary != "none") {
    std::string vpath = a.vocabulary;
    if (vpath == "default") {
      XMAP_ASSIGN_OR_REPORT(vpath, default_vocabulary_path(ctx));
    }
    XMAP_ASSIGN_OR_REPORT(opts.vocabulary, read_file(vpath, kMaxVocabularyBytes));
    auto v = vision::Vocabulary::parse(opts.vocabulary);
    if (!v.ok()) return report(ctx, v.status().with_context(fmt::format("{}: ", vpath)));
    vision::FeatureParams fp;
    fp.features = a.features;
    opts.format.features = fp.serialize();
  }
  auto repo = Repository::init(path.string(), opts);
  if (!repo.ok()) {
    if (repo.status().code() == Code::conflict) return report(ctx, Status(Code::io, repo.status().message()));
    return report(ctx, repo.status());
  }
  *ctx.out << "Initialized empty xmap repository in " << repo->git_dir() << "\n";
  return kExitOk;
}

}  // namespace

void setup_init(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<InitArgs>();
  CLI::App* cmd = app.add_subcommand("init", "Create an empty xmap repository");
  cmd->add_option("--fanout", a->fanout, "Directory levels above each node blob, 0..3 (default 2)")
      ->check(CLI::Range(0, 3));
  cmd->add_option("--choice", a->choice,
                  "Γ_M's choice policy for the fleet: inliers (default), appearance or memory")
      ->check(CLI::IsMember({"inliers", "appearance", "memory"}));
  cmd->add_option("--agent", a->agent, "Default recording agent (config xmap.agent)");
  cmd->add_option("--vocabulary", a->vocabulary,
                  "The fleet's place vocabulary: default (trained from Debian's photographs), a file from "
                  "xmap vocab train, or none (a map that cannot see)");
  cmd->add_option("--features", a->features, "ORB features per frame for the fleet (default 1000)")
      ->check(CLI::Range(100, 5000));
  cmd->add_option("DIR", a->dir, "Where to create it (default .)");
  cmd->callback([a, &ctx] { ctx.exit_code = run_init(ctx, *a); });
}

}  // namespace xmap::cli
