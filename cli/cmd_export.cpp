// xmap export: the live map as JSON lines (round-trips through record) or Graphviz dot.
#include <algorithm>
#include <fstream>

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

Status write_export(const Repository& repo, const Oid& tree, const std::string& format, std::ostream& o) {
  std::vector<std::pair<Uuid, Oid>> nodes, tombs;
  XMAP_TRY(collect(repo, tree, EntryKind::node, nodes));
  std::string line;
  if (format == "dot") {
    o << "digraph xmap {\n";
    for (const auto& [id, blob] : nodes) {
      XMAP_ASSIGN(Node n, repo.read_node(blob));
      o << "  \"" << id.to_string() << "\"";
      if (n.product) {
        line.clear();
        append_json_string(*n.product, line);
        o << " [label=" << line << "]";
      }
      o << ";\n";
      for (const Edge& e : n.edges)
        o << "  \"" << id.to_string() << "\" -> \"" << e.to.to_string() << "\" [label=\"" << edge_kind_name(e.kind)
          << "\"];\n";
    }
    o << "}\n";
    return Status::Ok();
  }
  XMAP_TRY(collect(repo, tree, EntryKind::tombstone, tombs));
  for (const auto& [id, blob] : nodes) {
    XMAP_ASSIGN(Node n, repo.read_node(blob));
    line.clear();
    node_to_json(n, line);
    o << line << "\n";
  }
  for (const auto& [id, blob] : tombs) {
    XMAP_ASSIGN(Tombstone t, repo.read_tombstone(blob));
    line.clear();
    tombstone_to_json(t, line);
    o << line << "\n";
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
