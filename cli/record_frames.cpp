// xmap record --frames: one foray's camera frames become one patch by Experience-Based
// Navigation (libxmap/include/xmap/vision/ebn.h). Linked into xmap-vision only.
#include "vision.h"
#include "xmap/storage/live.h"

namespace xmap::cli {

int run_record_frames(Context& ctx, Repository& repo, const PatchOptions& opts, const RecordArgs& a) {
  XMAP_ASSIGN_OR_REPORT(ForayTables tables, read_foray_tables(a.foray));
  XMAP_ASSIGN_OR_REPORT(Oid head, repo.resolve("HEAD"));
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(head));
  XMAP_ASSIGN_OR_REPORT(std::unique_ptr<vision::Localiser> loc, repo_localiser(repo, info.tree));
  vision::ExperienceOptions eo;
  eo.agent = opts.agent;
  // By default the commit time mixed with the commit recorded on: two forays recorded at one
  // (pinned) time still draw different ids, and the same foray on the same map and time the same.
  uint64_t on = 0;
  for (int i = 0; i < 8; ++i) on = on << 8 | head.bytes[size_t(i)];
  eo.seed = a.seed ? a.seed : static_cast<uint64_t>(opts.time) ^ on;
  vision::Foray foray(*loc, eo, live_neighbours(repo, info.tree));
  size_t frames = 0, localised = 0, added = 0;
  Status s = drive_foray(ctx, a.foray, tables, *loc, foray, !tables.truth.empty(),
                         [&](const vision::ForayFrame&, const vision::FrameOutcome& o) {
                           ++frames;
                           localised += o.localisation.ok;
                           added += o.added;
                         });
  if (!s.ok()) return report(ctx, s);
  PatchInput patch = foray.patch();
  if (patch.empty()) return report(ctx, Error(Code::invalid, "'{}': no frame had enough features to record", a.foray.frames));
  XMAP_ASSIGN_OR_REPORT(PatchResult r, record_patch(repo, patch, a.foray.frames, opts));
  if (!a.json)
    *ctx.out << fmt::format("{} frames: {} localised ({:.1f}%), {} experiences added\n", frames, localised,
                            frames ? 100.0 * double(localised) / double(frames) : 0.0, added);
  print_patch_result(ctx, r, a.json);
  return kExitOk;
}


}  // namespace xmap::cli
