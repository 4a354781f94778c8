#include "transfer.h"

#include <unistd.h>

#include <chrono>

namespace xmap::cli {

FetchOptions transfer_options(Context& ctx, bool quiet) {
  FetchOptions o;
  if (quiet || !::isatty(2)) return o;
  auto start = std::chrono::steady_clock::now();
  auto last = start - std::chrono::seconds(1);
  o.progress = [&ctx, start, last](const TransferProgress& p) mutable {
    auto now = std::chrono::steady_clock::now();
    bool done = p.total_objects && p.indexed_objects == p.total_objects;
    if (now - last < std::chrono::milliseconds(100) && !done) return;
    last = now;
    double secs = std::chrono::duration<double>(now - start).count();
    *ctx.err << fmt::format("\rReceiving objects: {}/{}, {:.1f} KiB, {:.1f} KiB/s{}", p.received_objects,
                            p.total_objects, double(p.received_bytes) / 1024,
                            secs > 0 ? double(p.received_bytes) / 1024 / secs : 0.0, done ? "\n" : "")
               << std::flush;
  };
  return o;
}

nlohmann::json fetch_json(const FetchReport& r) {
  nlohmann::json branches = nlohmann::json::object();
  for (const auto& [name, id] : r.branches) branches[name] = id.hex();
  return {{"branches", branches}, {"head", r.head_branch}, {"commits", r.commits},
          {"objects", r.objects}, {"bytes", r.bytes}};
}

void print_fetch(Context& ctx, const std::string& remote, const FetchReport& r) {
  *ctx.err << fmt::format("fetched {} new commit{} ({} objects, {} bytes)\n", r.commits, r.commits == 1 ? "" : "s",
                          r.objects, r.bytes);
  for (const auto& [name, id] : r.branches) {
    if (remote == "FETCH_HEAD" && name != r.head_branch) continue;
    *ctx.err << (remote == "FETCH_HEAD" ? fmt::format("  {} -> FETCH_HEAD\n", id.short_hex())
                                        : fmt::format("  {} -> {}/{}\n", id.short_hex(), remote, name));
  }
}

}  // namespace xmap::cli
