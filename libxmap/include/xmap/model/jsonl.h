// The JSON-lines patch format that `xmap record --nodes` reads and `xmap export` writes
// (xmap-record(1)). One line per node insertion, deletion or tombstone.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "xmap/model/node.h"
#include "xmap/status.h"

namespace xmap {

// A patch as read from input: the set of atomic elements of Section IV-C. Every element names
// its 1-based input line, so later checks (against the repository) can report it.
struct PatchInput {
  struct Insert { Node node; size_t line; };
  struct Delete { Uuid id; size_t line; };
  struct Bury { Tombstone tombstone; size_t line; };  // an explicit tombstone line
  // The localiser matched node `id` `count` more times: path memory (Section IV-E). `agent`
  // empty: the recording agent.
  struct Visit { Uuid id; uint64_t count; size_t line; std::string agent = {}; };
  // A localiser verdict that two nodes show one place, as `xmap export` writes it: `pose` is
  // the greater id's pose in the smaller's frame.
  struct MatchLine { Uuid a, b; float score; uint32_t inliers; Pose pose; size_t line; };
  std::vector<Insert> inserts;
  std::vector<Delete> deletes;
  std::vector<Bury> tombstones;
  std::vector<Visit> visits;
  std::vector<MatchLine> matches;

  bool empty() const {
    return inserts.empty() && deletes.empty() && tombstones.empty() && visits.empty() && matches.empty();
  }
};

// Parses JSON lines. `text` must be followed by at least kJsonPadding readable bytes (use
// read_padded). Nodes without "agent" get `default_agent`. Every node and tombstone comes back
// canonical. Errors are Code::invalid and read "SOURCE:LINE: what was wrong"; an id that occurs
// twice in the input is an error naming both lines.
Result<PatchInput> parse_patch_jsonl(std::string_view text, std::string_view source,
                                     std::string_view default_agent);

inline constexpr size_t kJsonPadding = 64;
// A string with kJsonPadding spare bytes after size(), as the parser needs.
std::string make_padded(std::string s);

// Serialises a node (or tombstone) as one JSON line, without the newline, in the form
// parse_patch_jsonl reads back to the identical node.
void node_to_json(const Node& n, std::string& out);
void tombstone_to_json(const Tombstone& t, std::string& out);
// One line per pair (from the smaller id's list) and per (node, agent) of path memory.
void match_to_json(const Uuid& id, const Match& m, std::string& out);
void visit_to_json(const Uuid& id, const std::string& agent, uint64_t count, std::string& out);
void append_json_string(std::string_view s, std::string& out);

}  // namespace xmap
