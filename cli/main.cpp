// xmap: a Git-like tool that versions robot experience maps. main only builds the command
// table, parses, and returns the command's exit code.
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <exception>

#include "common.h"
#include "vision.h"
#ifdef XMAP_VISION
#include <opencv2/core/utils/logger.hpp>
#endif

namespace {

constexpr xmap::cli::Setup kCommands[] = {
    xmap::cli::setup_init,  xmap::cli::setup_record, xmap::cli::setup_delete, xmap::cli::setup_revert,
    xmap::cli::setup_log,   xmap::cli::setup_show,   xmap::cli::setup_state,  xmap::cli::setup_stats,
    xmap::cli::setup_diff,  xmap::cli::setup_export, xmap::cli::setup_fsck,   xmap::cli::setup_merge,
    xmap::cli::setup_remote, xmap::cli::setup_fetch, xmap::cli::setup_pull, xmap::cli::setup_push, xmap::cli::setup_clone, xmap::cli::setup_hooks, xmap::cli::setup_simulate,
    xmap::cli::setup_serve, xmap::cli::setup_market, xmap::cli::setup_trade, xmap::cli::setup_proxy,
    xmap::cli::setup_signers,
#ifdef XMAP_VISION
    xmap::cli::setup_vocab, xmap::cli::setup_world, xmap::cli::setup_localise, xmap::cli::setup_fleet,
#else
    xmap::cli::setup_forward_vocab, xmap::cli::setup_forward_world, xmap::cli::setup_forward_localise,
    xmap::cli::setup_forward_fleet,
#endif
};

}  // namespace

int main(int argc, char** argv) {
  using namespace xmap::cli;
  keep_arguments(argc, argv);
#ifdef XMAP_VISION
  record_frames_runner = run_record_frames;
  // OpenCV logs to stderr on its own (a codec's complaint, a backend it tried); xmap reports
  // every failure itself, once, as an error line.
  cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
#endif
  Context ctx;
  CLI::App app{"xmap: version robot experience maps in git repositories", "xmap"};
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default(false);
  // As git's -C: change directory at once, so that every relative path (repository, --nodes,
  // -o) is taken from PATH; repeated -C options compose.
  std::string chdir_error;
  app.add_option_function<std::vector<std::string>>(
         "-C",
         [&](const std::vector<std::string>& dirs) {
           for (const std::string& d : dirs)
             if (chdir_error.empty() && ::chdir(d.c_str()) != 0)
               chdir_error = fmt::format("cannot change to '{}': {}", d, std::strerror(errno));
         },
         "Run as if xmap was started in PATH")
      ->type_name("PATH")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
      ->trigger_on_parse();
  app.set_version_flag("--version", std::string("xmap ") + XMAP_VERSION);
  for (Setup setup : kCommands) setup(app, ctx);
  // A failed -C must stop the command before it runs anywhere else.
  app.parse_complete_callback([&] {
    if (!chdir_error.empty()) throw CLI::RuntimeError(chdir_error, kExitFatal);
  });
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::RuntimeError& e) {
    std::cerr << "fatal: " << e.what() << "\n";
    return e.get_exit_code();
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitUsage;
  } catch (const std::exception& e) {
    std::cerr << "fatal: " << e.what() << "\n";
    return kExitFatal;
  }
  return ctx.exit_code;
}
