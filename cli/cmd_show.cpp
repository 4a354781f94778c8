// xmap show: a patch with its node-level diff, or one node.
#include "common.h"
#include "xmap/merge/diff.h"
#include "xmap/merge/merge.h"
#include "xmap/model/jsonl.h"
#include "xmap/storage/live.h"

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

void print_node(std::ostream& o, const Node& n) {
  o << "agent " << n.agent << "\n";
  if (n.time) o << fmt::format("t {}\n", *n.time);
  if (n.product) o << "product " << *n.product << "\n";
  for (const auto& [k, v] : n.quality) o << fmt::format("quality.{} {}\n", k, v);
  if (!n.descriptors.kind.empty())
    o << fmt::format("descriptors {} {}x{}\n", n.descriptors.kind, n.descriptors.size, n.descriptors.count());
  o << "keypoints " << n.keypoints.size() << "\nlandmarks " << n.landmarks.size() << "\n";
  for (const Edge& e : n.edges)
    o << "edge " << edge_kind_name(e.kind) << " " << e.to.to_string() << " " << pose_text(e.pose)
      << (e.covariance ? " covariance" : "") << "\n";
}

int show_node(Context& ctx, const Repository& repo, const Uuid& id, bool json) {
  XMAP_ASSIGN_OR_REPORT(Oid head, repo.head());
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(head));
  const Oid& state = info.tree;
  XMAP_ASSIGN_OR_REPORT(auto node_blob, repo.entry(state, EntryKind::node, id));
  XMAP_ASSIGN_OR_REPORT(auto tomb_blob, repo.entry(state, EntryKind::tombstone, id));
  XMAP_ASSIGN_OR_REPORT(auto sup_blob, repo.entry(state, EntryKind::superseded, id));
  XMAP_ASSIGN_OR_REPORT(auto match_blob, repo.entry(state, EntryKind::matches, id));
  XMAP_ASSIGN_OR_REPORT(auto memory_blob, repo.entry(state, EntryKind::memory, id));
  if (!node_blob && !tomb_blob) return report(ctx, Error(Code::not_found, "no node {} in HEAD", id.to_string()));
  std::optional<Tombstone> tomb;
  if (tomb_blob) {
    XMAP_ASSIGN_OR_REPORT(tomb, repo.read_tombstone(*tomb_blob));
  }
  std::optional<Node> node;
  if (node_blob || sup_blob) {
    XMAP_ASSIGN_OR_REPORT(node, repo.read_node(node_blob ? *node_blob : *sup_blob));
  }
  std::optional<MatchList> matches;
  if (match_blob) {
    XMAP_ASSIGN_OR_REPORT(matches, repo.read_matches(*match_blob));
  }
  std::optional<PathMemory> memory;
  if (memory_blob) {
    XMAP_ASSIGN_OR_REPORT(memory, repo.read_memory(*memory_blob));
  }
  const char* status = node_blob ? "live" : tomb->superseded ? "superseded" : "deleted";
  std::vector<LiveEdge> live;
  if (node_blob) {
    XMAP_ASSIGN_OR_REPORT(live, live_edges(repo, state, id));
  }

  if (json) {
    nlohmann::json j;
    if (node) {
      std::string line;
      node_to_json(*node, line);
      j = nlohmann::json::parse(line);
    } else {
      j["id"] = id.to_string();
    }
    j["status"] = status;
    if (tomb && tomb->superseded) {
      std::string line;
      tombstone_to_json(*tomb, line);
      auto t = nlohmann::json::parse(line);
      j["superseded_by"] = t["superseded_by"];
      j["superseded_pose"] = {{"translation", t["translation"]}, {"rotation", t["rotation"]}};
    }
    if (matches) {
      j["matches"] = nlohmann::json::array();
      for (const Match& m : matches->matches)
        j["matches"].push_back({{"node", m.other.to_string()}, {"score", m.score}, {"inliers", m.inliers}});
    }
    if (memory) {
      j["memory"] = nlohmann::json::object();
      for (const auto& [agent, n] : memory->visits) j["memory"][agent] = n;
    }
    if (node_blob) {
      j["live_edges"] = nlohmann::json::array();
      for (const LiveEdge& e : live) {
        Node carrier;  // node_to_json writes poses as record reads them
        carrier.id = e.to;
        carrier.edges.push_back(Edge{e.to, e.kind, e.pose, std::nullopt});
        std::string line;
        node_to_json(carrier, line);
        auto edge = nlohmann::json::parse(line)["edges"][0];
        edge["from"] = e.from.to_string();
        edge["target"] = e.target.to_string();
        j["live_edges"].push_back(edge);
      }
    }
    *ctx.out << j.dump() << "\n";
    return kExitOk;
  }
  auto& o = *ctx.out;
  o << "id " << id.to_string() << "\nstatus " << status << "\n";
  if (tomb && tomb->superseded)
    o << "superseded-by " << tomb->superseded->by.to_string() << " " << pose_text(tomb->superseded->pose) << "\n";
  if (node) print_node(o, *node);
  if (matches)
    for (const Match& m : matches->matches)
      o << fmt::format("match {} score {:.4f} inliers {}\n", m.other.to_string(), m.score, m.inliers);
  if (memory)
    for (const auto& [agent, n] : memory->visits) o << fmt::format("memory {} {}\n", agent, n);
  // The live map's edges that are not the node's own as stored: re-attached from a node
  // superseded into it, or followed through a superseded target.
  for (const LiveEdge& e : live)
    if (e.from != id || e.to != e.target)
      o << "live-edge " << edge_kind_name(e.kind) << " " << e.to.to_string() << " " << pose_text(e.pose) << " from "
        << e.from.to_string() << " target " << e.target.to_string() << "\n";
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
    if (info.parents.size() > 1) {
      RecordedMerge rec = parse_merge_message(info.message);
      auto& m = j["merge"];
      m["policy"] = info.trailer("Xmap-Policy");
      m["matches"] = nlohmann::json::array();
      for (const MatchDecision& x : rec.matches)
        m["matches"].push_back({{"ours", x.ours.to_string()}, {"theirs", x.theirs.to_string()},
                                {"score", x.score}, {"inliers", x.inliers}});
      m["superseded"] = nlohmann::json::array();
      m["revived"] = nlohmann::json::array();
      for (const Decision& x : rec.decisions) {
        if (x.by) m["superseded"].push_back({{"node", x.id.to_string()}, {"by", x.by->to_string()}});
        else m["revived"].push_back(x.id.to_string());
      }
    }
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
