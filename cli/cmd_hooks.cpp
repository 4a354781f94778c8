// xmap hooks install: put xmap's git hooks into a repository.
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "common.h"
#include "hooks_data.h"

namespace xmap::cli {
namespace {

struct HooksArgs {
  bool force = false;
};

int run_install(Context& ctx, const HooksArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  std::error_code ec;
  std::string self = std::filesystem::read_symlink("/proc/self/exe", ec).string();
  if (ec) self = "xmap";
  std::filesystem::path dir = std::filesystem::path(repo.git_dir()) / "hooks";
  std::filesystem::create_directories(dir, ec);
  for (const auto& hook : kHooks) {
    std::filesystem::path path = dir / hook.name;
    if (std::filesystem::exists(path) && !a.force)
      return report(ctx, Error(Code::invalid, "'{}' exists (use --force to replace it)", path.string()));
    std::string text = hook.text;
    for (size_t at; (at = text.find("@XMAP@")) != std::string::npos;) text.replace(at, 6, self);
    std::string tmp = path.string() + ".tmp";
    {
      std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
      f << text;
      if (!f) return report(ctx, Error(Code::io, "unable to write '{}'", tmp));
    }
    if (::chmod(tmp.c_str(), 0755) != 0 || std::rename(tmp.c_str(), path.c_str()) != 0)
      return report(ctx, Error(Code::io, "unable to install '{}': {}", path.string(), std::strerror(errno)));
    *ctx.out << "installed " << path.string() << "\n";
  }
  return kExitOk;
}

}  // namespace

void setup_hooks(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<HooksArgs>();
  CLI::App* cmd = app.add_subcommand("hooks", "Install xmap's git hooks into the repository");
  cmd->require_subcommand(1);
  CLI::App* install = cmd->add_subcommand("install", "Install the pre-receive hook (for a CENTRAL repository)");
  install->add_flag("-f,--force", a->force, "Replace hooks that exist");
  install->callback([a, &ctx] { ctx.exit_code = run_install(ctx, *a); });
}

}  // namespace xmap::cli
