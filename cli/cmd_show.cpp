// xmap show: a patch with its node-level diff, or one node.
#include "common.h"
#include "xmap/merge/diff.h"
#include "xmap/model/jsonl.h"

namespace xmap::cli {

void print_commit(Context& ctx, const CommitInfo& c);
nlohmann::json diff_json(const NodeDiff& d);
void print_diff(Context& ctx, const NodeDiff& d, bool stat);

namespace {

struct ShowArgs {
  std::string what;
  bool json = false;
};

std::string pose_text(const Pose& p) {
  return fmt::format("t=[{},{},{}] q=[{},{},{},{}]", p.translation.x(), p.translation.y(), p.translation.z(),
                     p.rotation.w(), p.rotation.x(), p.rotation.y(), p.rotation.z());
}

int show_node(Context& ctx, const Repository& repo, const Uuid& id, bool json) {
  XMAP_ASSIGN_OR_REPORT(Oid head, repo.head());
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(head));
  XMAP_ASSIGN_OR_REPORT(auto node_blob, repo.entry(info.tree, EntryKind::node, id));
  if (node_blob) {
    XMAP_ASSIGN_OR_REPORT(Node n, repo.read_node(*node_blob));
    if (json) {
      std::string line;
      node_to_json(n, line);
      auto j = nlohmann::json::parse(line);
      j["status"] = "live";
      *ctx.out << j.dump() << "\n";
      return kExitOk;
    }
    auto& o = *ctx.out;
    o << "id " << n.id.to_string() << "\nstatus live\nagent " << n.agent << "\n";
    if (n.time) o << fmt::format("t {}\n", *n.time);
    if (n.product) o << "product " << *n.product << "\n";
    for (const auto& [k, v] : n.quality) o << fmt::format("quality.{} {}\n", k, v);
    if (!n.descriptors.kind.empty())
      o << fmt::format("descriptors {} {}x{}\n", n.descriptors.kind, n.descriptors.size, n.descriptors.count());
    o << "keypoints " << n.keypoints.size() << "\nlandmarks " << n.landmarks.size() << "\n";
    for (const Edge& e : n.edges)
      o << "edge " << edge_kind_name(e.kind) << " " << e.to.to_string() << " " << pose_text(e.pose)
        << (e.covariance ? " covariance" : "") << "\n";
    return kExitOk;
  }
  XMAP_ASSIGN_OR_REPORT(auto tomb_blob, repo.entry(info.tree, EntryKind::tombstone, id));
  if (!tomb_blob) return report(ctx, Error(Code::not_found, "no node {} in HEAD", id.to_string()));
  XMAP_ASSIGN_OR_REPORT(Tombstone t, repo.read_tombstone(*tomb_blob));
  if (json) {
    std::string line;
    tombstone_to_json(t, line);
    auto j = nlohmann::json::parse(line);
    j["status"] = t.superseded ? "superseded" : "deleted";
    *ctx.out << j.dump() << "\n";
    return kExitOk;
  }
  *ctx.out << "id " << id.to_string() << "\nstatus " << (t.superseded ? "superseded" : "deleted") << "\n";
  if (t.superseded) {
    *ctx.out << "superseded-by " << t.superseded->by.to_string() << " " << pose_text(t.superseded->pose) << "\n";
    for (const Edge& e : t.superseded->edges)
      *ctx.out << "edge " << edge_kind_name(e.kind) << " " << e.to.to_string() << " " << pose_text(e.pose)
               << (e.covariance ? " covariance" : "") << "\n";
  }
  return kExitOk;
}

int run_show(Context& ctx, const ShowArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  if (auto id = Uuid::parse(a.what)) return show_node(ctx, repo, *id, a.json);
  XMAP_ASSIGN_OR_REPORT(Oid c, resolve_rev(repo, a.what));
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(c));
  NodeDiff d;
  if (!info.parents.empty()) {
    XMAP_ASSIGN_OR_REPORT(CommitInfo parent, repo.read_commit(info.parents[0]));
    XMAP_ASSIGN_OR_REPORT(d, diff_states(repo, parent.tree, info.tree));
  }
  if (a.json) {
    auto j = commit_json(info);
    j["diff"] = diff_json(d);
    *ctx.out << j.dump() << "\n";
    return kExitOk;
  }
  print_commit(ctx, info);
  *ctx.out << "\n";
  print_diff(ctx, d, false);
  return kExitOk;
}

}  // namespace

void setup_show(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<ShowArgs>();
  CLI::App* cmd = app.add_subcommand("show", "Show a patch or a node");
  cmd->add_option("WHAT", a->what, "A revision or a node UUID")->required();
  cmd->add_flag("--json", a->json, "Print JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_show(ctx, *a); });
}

}  // namespace xmap::cli
