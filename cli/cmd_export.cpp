// xmap export: the live map as JSON lines (round-trips through record) or Graphviz dot.
#include <algorithm>
#include <fstream>
#include <map>

#include "common.h"
#include "xmap/model/jsonl.h"

namespace xmap::cli {
namespace {

struct ExportArgs {
  std::string rev;
  std::string format = "jsonl";
  std::string output;
};

Status collect(const Repository& repo, const Oid& tree, EntryKind kind, std::vector<std::pair<Uuid, Oid>>& out) {
  XMAP_TRY(repo.for_each(tree, kind, [&](const Uuid& id, const Oid& blob) {
    out.emplace_back(id, blob);
    return Status::Ok();
  }));
  std::sort(out.begin(), out.end());
  return Status::Ok();
}

// Where the live map sees `id`: itself when live, else the end of its supersession chain.
Uuid survivor(const std::map<Uuid, Uuid>& by, Uuid id) {
  for (size_t steps = 0; steps < by.size(); ++steps) {
    auto it = by.find(id);
    if (it == by.end()) break;
    id = it->second;
  }
  return id;
}

Status write_dot(const Repository& repo, const std::vector<std::pair<Uuid, Oid>>& nodes,
                 const std::vector<std::pair<Uuid, Oid>>& superseded, const std::map<Uuid, Uuid>& by,
                 std::ostream& o) {
  std::string label;
  auto edges = [&](const Uuid& from, const Node& n, bool reattached) {
    for (const Edge& e : n.edges) {
      Uuid to = survivor(by, e.to);
      o << "  \"" << from.to_string() << "\" -> \"" << to.to_string() << "\" [label=\"" << edge_kind_name(e.kind)
        << "\"" << (reattached || to != e.to ? ",style=dashed" : "") << "];\n";
    }
  };
  o << "digraph xmap {\n";
  for (const auto& [id, blob] : nodes) {
    XMAP_ASSIGN(Node n, repo.read_node(blob));
    o << "  \"" << id.to_string() << "\"";
    if (n.product) {
      label.clear();
      append_json_string(*n.product, label);
      o << " [label=" << label << "]";
    }
    o << ";\n";
    edges(id, n, false);
  }
  // The live map re-attaches a superseded node's edges to its survivor (dashed).
  for (const auto& [id, blob] : superseded) {
    XMAP_ASSIGN(Node n, repo.read_node(blob));
    edges(survivor(by, id), n, true);
  }
  o << "}\n";
  return Status::Ok();
}

// JSON lines that `xmap record` on a repository of the same choice policy turns back into the
// same state: every node's content (live and superseded), deletions, the localiser's matches
// (from which record re-derives the supersessions) and path memory per agent.
Status write_export(const Repository& repo, const Oid& tree, const std::string& format, std::ostream& o) {
  std::vector<std::pair<Uuid, Oid>> nodes, superseded, tombs, matches, memory;
  XMAP_TRY(collect(repo, tree, EntryKind::node, nodes));
  XMAP_TRY(collect(repo, tree, EntryKind::superseded, superseded));
  XMAP_TRY(collect(repo, tree, EntryKind::tombstone, tombs));
  std::vector<Tombstone> deletions;
  std::map<Uuid, Uuid> by;
  for (const auto& [id, blob] : tombs) {
    XMAP_ASSIGN(Tombstone t, repo.read_tombstone(blob));
    if (t.superseded) by.emplace(id, t.superseded->by);
    else deletions.push_back(std::move(t));
  }
  if (format == "dot") return write_dot(repo, nodes, superseded, by, o);

  XMAP_TRY(collect(repo, tree, EntryKind::matches, matches));
  XMAP_TRY(collect(repo, tree, EntryKind::memory, memory));
  std::vector<std::pair<Uuid, Oid>> content = nodes;
  content.insert(content.end(), superseded.begin(), superseded.end());
  std::sort(content.begin(), content.end());
  std::string line;
  auto emit = [&] {
    o << line << "\n";
    line.clear();
  };
  for (const auto& [id, blob] : content) {
    XMAP_ASSIGN(Node n, repo.read_node(blob));
    node_to_json(n, line);
    emit();
  }
  for (const Tombstone& t : deletions) {
    tombstone_to_json(t, line);
    emit();
  }
  for (const auto& [id, blob] : matches) {
    XMAP_ASSIGN(MatchList list, repo.read_matches(blob));
    for (const Match& m : list.matches) {
      if (!(id < m.other)) continue;  // each pair once, from the smaller id's list
      match_to_json(id, m, line);
      emit();
    }
  }
  for (const auto& [id, blob] : memory) {
    XMAP_ASSIGN(PathMemory m, repo.read_memory(blob));
    for (const auto& [agent, count] : m.visits) {
      visit_to_json(id, agent, count, line);
      emit();
    }
  }
  return Status::Ok();
}

int run_export(Context& ctx, const ExportArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(Oid c, resolve_rev(repo, a.rev));
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(c));
  if (a.output.empty() || a.output == "-") return report(ctx, write_export(repo, info.tree, a.format, *ctx.out));
  // Written beside the target and renamed, so a failed export leaves no partial file.
  std::string tmp = a.output + ".tmp";
  std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
  if (!f) return report(ctx, Error(Code::invalid, "unable to write '{}'", a.output));
  Status s = write_export(repo, info.tree, a.format, f);
  f.close();
  if (s.ok() && !f) s = Error(Code::io, "unable to write '{}'", a.output);
  if (s.ok() && std::rename(tmp.c_str(), a.output.c_str()) != 0) s = Error(Code::io, "unable to rename '{}'", tmp);
  if (!s.ok()) std::remove(tmp.c_str());
  return report(ctx, s);
}

}  // namespace

void setup_export(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<ExportArgs>();
  CLI::App* cmd = app.add_subcommand("export", "Write the map as JSON lines or Graphviz dot");
  cmd->add_option("REV", a->rev, "Revision (default HEAD)");
  cmd->add_option("--format", a->format, "jsonl (default) or dot")->check(CLI::IsMember({"jsonl", "dot"}));
  cmd->add_option("-o,--output", a->output, "Write to FILE instead of stdout");
  cmd->callback([a, &ctx] { ctx.exit_code = run_export(ctx, *a); });
}

}  // namespace xmap::cli
