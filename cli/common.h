// What every command shares: the context, opening the repository, exit codes, printing.
#pragma once

#include <iostream>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "xmap/storage/patch.h"
#include "xmap/storage/repository.h"

// In a command's run function: declares `decl` from a Result, or reports its Status and
// returns the exit code.
#define XMAP_ASSIGN_OR_REPORT(decl, expr) \
  XMAP_AOR_IMPL(XMAP_CONCAT(xmap_aor_, __LINE__), decl, expr)
#define XMAP_AOR_IMPL(tmp, decl, expr)             \
  auto tmp = (expr);                               \
  if (!tmp.ok()) return ::xmap::cli::report(ctx, tmp.status()); \
  decl = std::move(tmp).value()

namespace xmap::cli {

// Exit codes, the same for every command (xmap(1)).
inline constexpr int kExitOk = 0;
inline constexpr int kExitRefused = 1;
inline constexpr int kExitFatal = 128;
inline constexpr int kExitUsage = 129;

struct Context {
  int exit_code = 0;
  std::ostream* out = &std::cout;
  std::ostream* err = &std::cerr;
  // The process environment, read only here in the CLI: the library never reads it.
  std::function<const char*(const char*)> getenv = [](const char* k) { return std::getenv(k); };
};

// Prints `status` as git does ("error: ..." for refusals, "fatal: ..." for failures) and
// returns the exit code it maps to.
int report(Context& ctx, const Status& status);

Result<Repository> open_repository(Context& ctx);
// Opens the repository and takes its writer lock for the command's lifetime, waiting up to
// xmap.lockTimeout seconds (default 60) for another xmap that writes it. Warns of the lock
// files of a killed writer that it removed.
Result<Repository> open_repository_for_write(Context& ctx);

// --agent, else xmap.agent, else user.name when it is a valid agent name, else "anonymous".
std::string resolve_agent(const Repository& repo, const std::string& flag);

// Commit time: GIT_COMMITTER_DATE (then GIT_AUTHOR_DATE) in git's "@SECONDS +HHMM" form, else now.
Result<std::pair<int64_t, int>> commit_time(Context& ctx);

// Fills options from the common flags of writing commands.
Result<PatchOptions> patch_options(Context& ctx, const Repository& repo, const std::string& agent,
                                   const std::string& message);

void print_patch_result(Context& ctx, const PatchResult& r, bool json);

std::string format_date(int64_t time, int offset_minutes);

// A subcommand registers itself; its callback stores the exit code in ctx.
using Setup = void (*)(CLI::App& app, Context& ctx);
void setup_init(CLI::App&, Context&);
void setup_record(CLI::App&, Context&);
void setup_delete(CLI::App&, Context&);
void setup_revert(CLI::App&, Context&);
void setup_log(CLI::App&, Context&);
void setup_show(CLI::App&, Context&);
void setup_state(CLI::App&, Context&);
void setup_stats(CLI::App&, Context&);
void setup_diff(CLI::App&, Context&);
void setup_export(CLI::App&, Context&);
void setup_fsck(CLI::App&, Context&);
void setup_merge(CLI::App&, Context&);
void setup_remote(CLI::App&, Context&);
void setup_fetch(CLI::App&, Context&);
void setup_pull(CLI::App&, Context&);
void setup_push(CLI::App&, Context&);
void setup_clone(CLI::App&, Context&);
void setup_hooks(CLI::App&, Context&);
void setup_signers(CLI::App&, Context&);
void setup_simulate(CLI::App&, Context&);
void setup_serve(CLI::App&, Context&);
void setup_market(CLI::App&, Context&);
void setup_trade(CLI::App&, Context&);
void setup_proxy(CLI::App&, Context&);
void setup_vocab(CLI::App&, Context&);
void setup_world(CLI::App&, Context&);
void setup_fleet(CLI::App&, Context&);
void setup_localise(CLI::App&, Context&);

// Resolves REV (default HEAD) to a commit.
Result<Oid> resolve_rev(const Repository& repo, const std::string& rev);

nlohmann::json commit_json(const CommitInfo& c);

}  // namespace xmap::cli
