// xmap world: make a street world, list its streets and conditions, drive forays through it.
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <sstream>

#include "common.h"
#include "xmap/world/world.h"

namespace xmap::cli {
namespace {

struct MakeArgs {
  std::string out;
  uint64_t seed = 1;
  std::string catalogue;
  double ppm = 40;
};

struct ForayArgs {
  std::string world;
  std::string street;
  std::string condition = "day";
  uint64_t seed = 1;
  double spacing = 1.0;
  size_t frames = 0;
  bool reverse = false;
  bool no_depth = false;
  bool quiet = false;
  std::string out;
};

struct StreetsArgs {
  std::string world;
  bool json = false;
};

// A world directory that is missing is the caller's mistake, not a failure of ours.
Result<world::World> open_world(const std::string& dir) {
  auto w = world::World::load(dir);
  if (!w.ok() && w.status().code() == Code::not_found) return Status(Code::invalid, w.status().message());
  return w;
}

// "\rrendering 12/450 frames" on stderr, at most ten times a second, when it is a terminal.
std::function<void(size_t, size_t)> progress_bar(Context& ctx, bool quiet, const char* what) {
  if (quiet || !::isatty(2)) return {};
  auto last = std::chrono::steady_clock::now() - std::chrono::seconds(1);
  return [&ctx, last, what](size_t done, size_t total) mutable {
    auto now = std::chrono::steady_clock::now();
    if (now - last < std::chrono::milliseconds(100) && done != total) return;
    last = now;
    constexpr int kWidth = 30;
    int filled = total ? int(kWidth * done / total) : kWidth;
    *ctx.err << fmt::format("\r{} [{}{}] {}/{}{}", what, std::string(size_t(filled), '#'),
                            std::string(size_t(kWidth - filled), ' '), done, total, done == total ? "\n" : "")
             << std::flush;
  };
}

int run_make(Context& ctx, const MakeArgs& a) {
  world::MakeOptions o;
  o.seed = a.seed;
  o.pixels_per_metre = a.ppm;
  if (!a.catalogue.empty()) {
    std::ifstream f(a.catalogue, std::ios::binary);
    if (!f) return report(ctx, Error(Code::invalid, "unable to open catalogue '{}'", a.catalogue));
    std::stringstream text;
    text << f.rdbuf();
    XMAP_ASSIGN_OR_REPORT(o.catalogue, world::parse_catalogue(text.str(), a.catalogue));
  }
  std::error_code ec;
  if (std::filesystem::exists(a.out, ec)) return report(ctx, Error(Code::invalid, "'{}' already exists", a.out));
  XMAP_ASSIGN_OR_REPORT(world::World w, world::World::make(o));
  Status s = w.save(a.out);
  if (!s.ok()) return report(ctx, s.code() == Code::conflict ? Status(Code::invalid, s.message()) : s);
  double metres = 0;
  for (const auto& st : w.streets()) metres += st.length;
  *ctx.out << fmt::format("made world '{}': {} streets, {:.0f} m, {} surfaces, {} textures (seed {})\n", a.out,
                          w.streets().size(), metres, w.surfaces().size(), w.texture_count(), w.seed());
  return kExitOk;
}

int run_foray(Context& ctx, const ForayArgs& a) {
  std::error_code ec;
  if (std::filesystem::exists(a.out, ec)) return report(ctx, Error(Code::invalid, "'{}' already exists", a.out));
  // Check the cheap arguments before loading the world's textures.
  XMAP_ASSIGN_OR_REPORT(world::Condition cond, world::find_condition(a.condition));
  (void)cond;
  XMAP_ASSIGN_OR_REPORT(world::World w, open_world(a.world));
  world::ForayOptions fo;
  fo.street = a.street;
  fo.condition = a.condition;
  fo.seed = a.seed;
  fo.spacing = a.spacing;
  fo.frames = a.frames;
  fo.reverse = a.reverse;
  XMAP_ASSIGN_OR_REPORT(world::Foray f, world::plan_foray(w, fo));
  world::WriteForayOptions wo;
  wo.depth = !a.no_depth;
  wo.progress = progress_bar(ctx, a.quiet, "rendering");
  Status s = world::write_foray(w, f, a.out, wo);
  if (!s.ok()) return report(ctx, s.code() == Code::conflict ? Status(Code::invalid, s.message()) : s);
  *ctx.out << fmt::format("wrote foray '{}': {} frames of {} under {} (seed {})\n", a.out, f.frames.size(),
                          a.street, a.condition, a.seed);
  return kExitOk;
}

int run_conditions(Context& ctx, bool json) {
  if (json) {
    nlohmann::json j = nlohmann::json::array();
    for (const auto& c : world::conditions())
      j.push_back({{"name", c.name},           {"description", c.description}, {"gain", c.gain},
                   {"gamma", c.gamma},         {"contrast", c.contrast},       {"temperature", c.temperature},
                   {"sky", c.sky},             {"noise", c.noise},             {"fog_distance", c.fog_distance},
                   {"fog_level", c.fog_level}, {"blur", c.blur},               {"streaks", c.streaks},
                   {"shadows", c.shadows},     {"sun_elevation", c.sun_elevation}, {"night", c.night},
                   {"change", c.change}});
    *ctx.out << j.dump(2) << "\n";
    return kExitOk;
  }
  for (const auto& c : world::conditions()) *ctx.out << fmt::format("{:<9} {}\n", c.name, c.description);
  return kExitOk;
}

int run_streets(Context& ctx, const StreetsArgs& a) {
  XMAP_ASSIGN_OR_REPORT(world::World w, open_world(a.world));
  nlohmann::json j = nlohmann::json::array();
  for (const auto& s : w.streets()) {
    std::vector<std::string> nb;
    for (size_t i : s.neighbours) nb.push_back(w.streets()[i].name);
    if (a.json) {
      j.push_back({{"name", s.name}, {"items", s.items}, {"length", s.length}, {"width", s.width},
                   {"start", {s.start.x(), s.start.y()}}, {"end", {s.end.x(), s.end.y()}}, {"neighbours", nb}});
    } else {
      *ctx.out << fmt::format("{:<12} {:>3} items {:>6.1f} m  width {:>4.1f} m  ({:.1f},{:.1f}) -> ({:.1f},{:.1f})  "
                              "next to {}\n",
                              s.name, s.items, s.length, s.width, s.start.x(), s.start.y(), s.end.x(), s.end.y(),
                              fmt::join(nb, ","));
    }
  }
  if (a.json) *ctx.out << j.dump(2) << "\n";
  return kExitOk;
}

}  // namespace

void setup_world(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand("world", "Make a street world and drive forays through it");
  cmd->require_subcommand(1);

  auto m = std::make_shared<MakeArgs>();
  CLI::App* make = cmd->add_subcommand("make", "Make a world directory from the photographs of opencv-doc");
  make->add_option("--out", m->out, "World directory to create (must not exist)")->required();
  make->add_option("--seed", m->seed, "World seed (default 1)");
  make->add_option("--catalogue", m->catalogue, "Streets as 'NAME ITEMS LENGTH' lines (default: Table I)");
  make->add_option("--pixels-per-metre", m->ppm, "Texture resolution (default 40)");
  make->callback([m, &ctx] { ctx.exit_code = run_make(ctx, *m); });

  auto f = std::make_shared<ForayArgs>();
  CLI::App* foray = cmd->add_subcommand("foray", "Render a drive along one street, with ground truth");
  foray->add_option("--world", f->world, "World directory")->required();
  foray->add_option("--street", f->street, "Street to drive")->required();
  foray->add_option("--condition", f->condition, "Condition (default day; see 'xmap world conditions')");
  foray->add_option("--seed", f->seed, "Foray seed (default 1)");
  foray->add_option("--spacing", f->spacing, "Metres between frames (default 1)");
  foray->add_option("--frames", f->frames, "At most N frames (default: the whole street)");
  foray->add_flag("--reverse", f->reverse, "Drive from the street's end to its start");
  foray->add_flag("--no-depth", f->no_depth, "Do not write depth/");
  foray->add_flag("-q,--quiet", f->quiet, "No progress bar");
  foray->add_option("--out", f->out, "Foray directory to create (must not exist)")->required();
  foray->callback([f, &ctx] { ctx.exit_code = run_foray(ctx, *f); });

  auto cj = std::make_shared<bool>(false);
  CLI::App* conds = cmd->add_subcommand("conditions", "List the conditions a foray can be rendered under");
  conds->add_flag("--json", *cj, "Print them with their parameters as JSON");
  conds->callback([cj, &ctx] { ctx.exit_code = run_conditions(ctx, *cj); });

  auto s = std::make_shared<StreetsArgs>();
  CLI::App* streets = cmd->add_subcommand("streets", "List the streets of a world");
  streets->add_option("--world", s->world, "World directory")->required();
  streets->add_flag("--json", s->json, "Print as JSON");
  streets->callback([s, &ctx] { ctx.exit_code = run_streets(ctx, *s); });
}

}  // namespace xmap::cli
