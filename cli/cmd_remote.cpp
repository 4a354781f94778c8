// xmap remote: the peers this robot trades with (git's remote.NAME.url).
#include "common.h"
#include "xmap/storage/remote.h"

namespace xmap::cli {
namespace {

struct RemoteArgs {
  std::string name, url;
};

}  // namespace

void setup_remote(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<RemoteArgs>();
  CLI::App* cmd = app.add_subcommand("remote", "Add, remove or list peers");
  cmd->require_subcommand(1);
  CLI::App* add = cmd->add_subcommand("add", "Add a peer");
  add->add_option("NAME", a->name, "Name of the peer")->required();
  add->add_option("URL", a->url, "Path, file://, git:// or ssh URL")->required();
  // Adding and removing write the config and (remove) refs: they take turns with other writers.
  add->callback([a, &ctx] {
    auto repo = open_repository_for_write(ctx);
    ctx.exit_code = repo.ok() ? report(ctx, remote_add(repo->git_dir(), a->name, a->url)) : report(ctx, repo.status());
  });
  CLI::App* remove = cmd->add_subcommand("remove", "Remove a peer and its remote-tracking refs");
  remove->add_option("NAME", a->name, "Name of the peer")->required();
  remove->callback([a, &ctx] {
    auto repo = open_repository_for_write(ctx);
    ctx.exit_code = repo.ok() ? report(ctx, remote_remove(repo->git_dir(), a->name)) : report(ctx, repo.status());
  });
  CLI::App* list = cmd->add_subcommand("list", "List peers: NAME URL");
  list->callback([&ctx] {
    auto repo = open_repository(ctx);
    if (!repo.ok()) {
      ctx.exit_code = report(ctx, repo.status());
      return;
    }
    auto remotes = remote_list(repo->git_dir());
    if (!remotes.ok()) {
      ctx.exit_code = report(ctx, remotes.status());
      return;
    }
    for (const auto& [name, url] : *remotes) *ctx.out << name << " " << url << "\n";
  });
}

}  // namespace xmap::cli
