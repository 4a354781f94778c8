// xmap: a Git-like tool that versions robot experience maps. main only builds the command
// table, parses, and returns the command's exit code.
#include <exception>

#include "common.h"

namespace {

constexpr xmap::cli::Setup kCommands[] = {
    xmap::cli::setup_init,  xmap::cli::setup_record, xmap::cli::setup_delete, xmap::cli::setup_revert,
    xmap::cli::setup_log,   xmap::cli::setup_show,   xmap::cli::setup_state,  xmap::cli::setup_stats,
    xmap::cli::setup_diff,  xmap::cli::setup_export, xmap::cli::setup_fsck,
};

}  // namespace

int main(int argc, char** argv) {
  using namespace xmap::cli;
  Context ctx;
  CLI::App app{"xmap: version robot experience maps in git repositories", "xmap"};
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default(false);
  app.add_option("-C", ctx.dir, "Run as if xmap was started in PATH")->type_name("PATH");
  app.set_version_flag("--version", std::string("xmap ") + XMAP_VERSION);
  for (Setup setup : kCommands) setup(app, ctx);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitUsage;
  } catch (const std::exception& e) {
    std::cerr << "fatal: " << e.what() << "\n";
    return kExitFatal;
  }
  return ctx.exit_code;
}
