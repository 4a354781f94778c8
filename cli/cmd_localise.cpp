// xmap localise: localise a foray against the map without recording it; per frame the node,
// inliers, score, pose and time; in summary the success rate, false localisations where ground
// truth is given, and drop-outs (metres on odometry alone between localisations), P(X >= x).
#include <algorithm>
#include <cmath>

#include "common.h"
#include "plot.h"
#include "vision.h"
#include "xmap/model/codec.h"
#include "xmap/storage/live.h"

namespace xmap::cli {
namespace {

struct LocaliseArgs {
  ForayInput foray;
  std::string rev = "HEAD";
  std::string plot;
  bool json = false;
};

nlohmann::json pose_json(const Pose& p) {
  return {{"translation", {p.translation.x(), p.translation.y(), p.translation.z()}},
          {"rotation", {p.rotation.w(), p.rotation.x(), p.rotation.y(), p.rotation.z()}}};
}

int run_localise(Context& ctx, const LocaliseArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(ForayTables tables, read_foray_tables(a.foray));
  XMAP_ASSIGN_OR_REPORT(Oid commit, repo.resolve(a.rev));
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(commit));
  XMAP_ASSIGN_OR_REPORT(std::unique_ptr<vision::Localiser> loc, repo_localiser(repo, info.tree));
  std::optional<Gnuplot> gnuplot;
  if (!a.plot.empty()) {
    XMAP_ASSIGN_OR_REPORT(gnuplot, find_gnuplot(ctx));
  }
  // Ground truth of the map's nodes, for false localisations.
  std::map<Uuid, Pose> truth_of;
  if (!tables.truth.empty()) {
    Status s = repo.for_each(info.tree, EntryKind::node, [&](const Uuid& id, const Oid& blob) -> Status {
      XMAP_ASSIGN(Node n, repo.read_node(blob));
      if (auto t = vision::truth_of(n.quality)) truth_of[id] = *t;
      return Status::Ok();
    });
    if (!s.ok()) return report(ctx, s);
  }
  vision::ExperienceOptions eo;
  eo.record = false;
  vision::Foray foray(*loc, eo, live_neighbours(repo, info.tree));
  size_t frames = 0, localised = 0, judged = 0, false_loc = 0;
  double ms_total = 0;
  nlohmann::json jframes = nlohmann::json::array();
  Status s = drive_foray(
      ctx, a.foray, tables, *loc, foray, false, [&](const vision::ForayFrame& f, const vision::FrameOutcome& o) {
        ++frames;
        const vision::Localisation& l = o.localisation;
        double ms = f.view.features.count() ? l.timing.query_ms + l.timing.verify_ms : 0;
        ms_total += ms;
        std::optional<bool> wrong;
        std::optional<PoseError> err;
        if (l.ok) {
          ++localised;
          auto ft = tables.truth.find(f.name);
          auto nt = truth_of.find(l.node);
          if (ft != tables.truth.end() && nt != truth_of.end()) {
            ++judged;
            if (l.metric) {
              err = pose_error(compose(nt->second, l.pose), ft->second);
            } else {
              // Up to scale: the rotation must hold, and the node must show the frame's place,
              // within kUnscaledReach metres, counted as the 2 m of a metric pose.
              constexpr double kUnscaledReach = 10.0;
              PoseError e;
              e.degrees = (nt->second.rotation * l.pose.rotation).angularDistance(ft->second.rotation) * 180.0 / M_PI;
              double apart = (nt->second.translation - ft->second.translation).norm();
              e.metres = apart > kUnscaledReach ? apart : 0.0;
              err = e;
            }
            wrong = err->metres > 2.0 || err->degrees > 10.0;
            false_loc += *wrong;
          }
        }
        if (a.json) {
          nlohmann::json j = {{"frame", f.name}, {"localised", l.ok}, {"features", f.view.features.count()},
                              {"candidates", l.candidates}, {"ms", ms}, {"dropout", o.dropout}};
          if (l.ok) {
            j["node"] = l.node.to_string();
            j["inliers"] = l.inliers;
            j["score"] = l.score;
            j["geometry"] = vision::geometry_name(l.geometry);
            j["metric"] = l.metric;
            j["pose"] = pose_json(l.pose);
          }
          if (err) {
            j["error_m"] = err->metres;
            j["error_deg"] = err->degrees;
            j["false"] = *wrong;
          }
          jframes.push_back(j);
        } else if (l.ok) {
          *ctx.out << fmt::format("{} {} inliers {} score {:.3f} {} t {:.3f} {:.3f} {:.3f} {:.1f} ms{}\n", f.name,
                                  l.node.to_string(), l.inliers, l.score, vision::geometry_name(l.geometry),
                                  l.pose.translation.x(), l.pose.translation.y(), l.pose.translation.z(), ms,
                                  wrong && *wrong ? " FALSE" : "");
        } else {
          *ctx.out << fmt::format("{} lost {:.1f} ms\n", f.name, ms);
        }
      });
  if (!s.ok()) return report(ctx, s);
  std::vector<double> drops = foray.dropouts();
  std::sort(drops.begin(), drops.end());
  double rate = frames ? double(localised) / double(frames) : 0;
  double max_drop = drops.empty() ? 0 : drops.back();
  if (a.json) {
    nlohmann::json j = {{"frames", frames},
                        {"localised", localised},
                        {"success_rate", rate},
                        {"map_nodes", loc->size()},
                        {"mean_ms", frames ? ms_total / double(frames) : 0},
                        {"dropouts", drops},
                        {"max_dropout", max_drop},
                        {"frames_judged", judged},
                        {"false_localisations", false_loc},
                        {"per_frame", jframes}};
    *ctx.out << j.dump() << "\n";
  } else {
    *ctx.out << fmt::format("{} frames, {} localised ({:.1f}%) against {} nodes, {:.2f} ms a frame\n", frames,
                            localised, 100 * rate, loc->size(), frames ? ms_total / double(frames) : 0);
    if (!tables.truth.empty())
      *ctx.out << fmt::format("false localisations: {} of {} judged (more than 2 m or 10 degrees off)\n", false_loc,
                              judged);
    *ctx.out << fmt::format("drop-outs: {}, longest {:.1f} m\n", drops.size(), max_drop);
  }
  if (gnuplot) {
    Plot p;
    p.title = fmt::format("drop-outs: {} frames, {:.1f}% localised", frames, 100 * rate);
    p.x.label = "x, metres on odometry alone";
    p.y.label = "P(X >= x)";
    p.y.min = 0;
    p.y.max = 1.05;
    p.key = "top right";
    PlotSeries ser{"this foray", PlotKind::steps, {}, {}, {}, ""};
    for (size_t i = 0; i < drops.size(); ++i) {
      ser.x.push_back(drops[i]);
      ser.y.push_back(double(drops.size() - i) / double(drops.size()));
    }
    p.series.push_back(ser);
    if (Status ps = render_png(*gnuplot, p, a.plot); !ps.ok()) return report(ctx, ps);
  }
  return kExitOk;
}

}  // namespace

void setup_localise(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<LocaliseArgs>();
  CLI::App* cmd = app.add_subcommand("localise", "Localise a foray's frames against the map, recording nothing");
  cmd->alias("localize");

  cmd->add_option("--frames", a->foray.frames, "A directory of images (name order) or a video")->required();
  cmd->add_option("--depth", a->foray.depth, "Depth images named as the frames (16-bit mm or 32-bit m)");
  cmd->add_option("--right", a->foray.right, "Right stereo images named as the frames (needs --calib baseline)");
  cmd->add_option("--calib", a->foray.calib, "Camera calibration (OpenCV YAML: camera_matrix, baseline)");
  cmd->add_option("--odometry", a->foray.odometry, "Odometry per frame: NAME tx ty tz qx qy qz qw");
  cmd->add_option("--truth", a->foray.truth, "Ground-truth world pose per frame: counts false localisations");
  cmd->add_option("--rev", a->rev, "The map state to localise against (default HEAD)");
  cmd->add_option("--plot", a->plot, "Draw P(X >= x) of the drop-outs into this PNG file");
  cmd->add_flag("--json", a->json, "Print per-frame results and the summary as JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_localise(ctx, *a); });
}

}  // namespace xmap::cli
