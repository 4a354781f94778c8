#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <string_view>

#include "vision.h"

namespace xmap::cli {

RecordFramesFn record_frames_runner = nullptr;

namespace {
int g_argc = 0;
char** g_argv = nullptr;

CLI::App* setup_forward(CLI::App& app, Context& ctx, const char* name, const char* summary) {
  CLI::App* cmd = app.add_subcommand(name, summary);
  cmd->prefix_command();  // everything after the name is xmap-vision's to parse, -h included
  cmd->set_help_flag();
  cmd->callback([&ctx] { ctx.exit_code = forward_to_vision(ctx); });
  return cmd;
}
}  // namespace

void keep_arguments(int argc, char** argv) {
  g_argc = argc;
  g_argv = argv;
}

int forward_to_vision(Context& ctx) {
  std::error_code ec;
  std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  std::string program = (ec ? std::filesystem::path("xmap-vision") : exe.parent_path() / "xmap-vision").string();
  if (!g_argv) return report(ctx, Error(Code::io, "cannot run xmap-vision: the arguments were not kept"));
  // The same arguments, less -C: this process has changed directory already, and the relative
  // paths of the rest are taken from here.
  std::vector<char*> args{g_argv[0]};
  bool before_command = true;
  for (int i = 1; i < g_argc; ++i) {
    std::string_view a = g_argv[i];
    if (before_command && a == "-C") {
      ++i;
      continue;
    }
    if (before_command && a.size() > 2 && a.substr(0, 2) == "-C") continue;
    if (!a.empty() && a[0] != '-') before_command = false;
    args.push_back(g_argv[i]);
  }
  args.push_back(nullptr);
  std::cout.flush();
  ::execv(program.c_str(), args.data());
  return report(ctx, Error(Code::io, "cannot run '{}' (the commands that see need it): {}", program,
                           std::strerror(errno)));
}

void setup_forward_vocab(CLI::App& app, Context& ctx) {
  setup_forward(app, ctx, "vocab", "Train or describe a place vocabulary");
}
void setup_forward_world(CLI::App& app, Context& ctx) {
  setup_forward(app, ctx, "world", "Make a street world and drive forays through it");
}
void setup_forward_fleet(CLI::App& app, Context& ctx) {
  setup_forward(app, ctx, "fleet", "Run whole fleets of robots as repeatable state machines");
}
void setup_forward_localise(CLI::App& app, Context& ctx) {
  setup_forward(app, ctx, "localise", "Localise a foray's frames against the map, recording nothing")
      ->alias("localize");
}

}  // namespace xmap::cli
