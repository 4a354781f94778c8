// What fetch, pull, push and clone share: progress on a terminal, and the JSON report.
#pragma once

#include "common.h"
#include "xmap/merge/fetch.h"

namespace xmap::cli {

// Progress on stderr ("objects N/M, X KiB, Y KiB/s") when stderr is a terminal and not quiet.
FetchOptions transfer_options(Context& ctx, bool quiet);
nlohmann::json fetch_json(const FetchReport& r);
void print_fetch(Context& ctx, const std::string& remote, const FetchReport& r);

}  // namespace xmap::cli
