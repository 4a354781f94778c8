// The localiser on the street world (issue 4's figures), in one run:
//   ebn    a street driven F times under changing conditions by Experience-Based Navigation:
//          success rate against the map as it stood, nodes added, false localisations
//          (pose > 2 m / 10° from ground truth); never-seen places (another street, vtest.avi)
//   speed  end to end (extract + query + verify) at 640x480, 1000 ORB features, pipelined on
//          every core: frames per second and milliseconds per stage (target >= 64 fps)
//   scale  localisation time against a map of N1 nodes and of N2 nodes (target t2/t1 <= 2)
//   merge  Γ_M with this localiser on two robots' forays of each of nine streets: precision
//          and recall of its pairs against ground truth, and the merged map against either
//          robot's alone
// Usage: bench_localise [FORAYS [N1 [N2 [STREETS]]]] [--keep]; defaults 10 1000 20000 9 (STREETS:
// the merge section's, of nine). Prints PASS/FAIL.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <fstream>
#include <map>
#include <optional>
#include <thread>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "bench_util.h"
#include "plot.h"
#include "xmap/merge/merge.h"
#include "xmap/model/codec.h"
#include "xmap/storage/patch.h"
#include "xmap/vision/ebn.h"
#include "xmap/fleet/cache.h"
#include "xmap/vision/frames.h"
#include "xmap/vision/localiser.h"
#include "xmap/vision/pipeline.h"
#include "xmap/world/world.h"

namespace {

using namespace xmap;
using namespace xmap::vision;
using bench::Clock;
using bench::since;

template <typename T>
T need(Result<T> r, const char* what) {
  if (!r.ok()) throw bench::Error(fmt::format("{}: {}", what, r.status().message()));
  return std::move(r).value();
}

std::shared_ptr<const Vocabulary> load_vocabulary() {
  std::ifstream in(XMAP_DEFAULT_VOCABULARY, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return std::make_shared<Vocabulary>(need(Vocabulary::parse(bytes), "default vocabulary " XMAP_DEFAULT_VOCABULARY));
}

struct Frame {
  View view;
  Pose truth;  // world_from_camera
  Pose odometry;
  std::string product;
};

unsigned cores() { return std::max(1u, std::thread::hardware_concurrency()); }

// Renders and extracts a foray's frames on every core.
std::vector<Frame> make_frames(const world::World& w, const world::Renderer& r, const Localiser& loc,
                               const world::ForayOptions& o, double* render_s = nullptr, double* extract_s = nullptr) {
  world::Foray f = need(world::plan_foray(w, o), "plan_foray");
  std::vector<Frame> out(f.frames.size());
  std::atomic<size_t> next{0};
  std::atomic<int64_t> rns{0}, ens{0};
  Intrinsics k = fleet::intrinsics_of(r.camera());
  auto work = [&] {
    for (size_t i; (i = next++) < out.size();) {
      auto t0 = Clock::now();
      cv::Mat depth;
      cv::Mat g = r.render(f, i, &depth);
      auto t1 = Clock::now();
      out[i].view = loc.make_view(g, k, &depth, nullptr);
      auto t2 = Clock::now();
      rns += std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count();
      ens += std::chrono::duration_cast<std::chrono::nanoseconds>(t2 - t1).count();
      out[i].truth = f.frames[i].world_from_camera;
      out[i].odometry = f.frames[i].odometry;
      out[i].product = f.frames[i].product;
    }
  };
  std::vector<std::thread> pool;
  for (unsigned c = 0; c < cores(); ++c) pool.emplace_back(work);
  for (auto& t : pool) t.join();
  if (render_s) *render_s += double(rns) * 1e-9;
  if (extract_s) *extract_s += double(ens) * 1e-9;
  return out;
}

// The ground truth a node was recorded with (set_truth).
Pose truth_of(const Node& n) { return *vision::truth_of(n.quality); }

bool pose_ok(const Pose& est, const Pose& truth) {
  double m = (est.translation - truth.translation).norm();
  double deg = est.rotation.angularDistance(truth.rotation) * 180 / M_PI;
  return m <= 2.0 && deg <= 10.0;
}

struct ForayResult {
  size_t frames = 0, localised = 0, judged = 0, false_loc = 0, added = 0;
  std::vector<Node> nodes;
};

// One foray by EBN against `map` (nodes by id for ground truth). New nodes come back canonical.
ForayResult drive(const Localiser& map, const std::map<Uuid, Node>& known, const std::vector<Frame>& frames,
                  const std::string& agent, uint64_t seed, bool record) {
  ExperienceOptions eo;
  eo.agent = agent;
  eo.seed = seed;
  eo.record = record;
  Foray foray(map, eo);
  ForayResult r;
  for (size_t i = 0; i < frames.size(); ++i) {
    ForayFrame f;
    f.view = frames[i].view;
    f.name = fmt::format("{:06}", i);
    if (i) f.odometry = frames[i].odometry;
    f.product = frames[i].product;
    f.time = double(i);
    Node holder;
    vision::set_truth(holder.quality, frames[i].truth);
    f.quality = holder.quality;
    FrameOutcome o = foray.step(std::move(f));
    ++r.frames;
    if (o.localisation.ok) {
      ++r.localised;
      auto it = known.find(o.localisation.node);
      if (it != known.end()) {
        ++r.judged;
        Pose est = compose(truth_of(it->second), o.localisation.pose);
        if (!pose_ok(est, frames[i].truth)) {
          ++r.false_loc;
          fmt::print("  false: frame {} inliers {} offset {:.1f} m, {:.1f} m / {:.1f} deg off\n", i,
                     o.localisation.inliers, o.localisation.pose.translation.norm(),
                     (est.translation - frames[i].truth.translation).norm(),
                     est.rotation.angularDistance(frames[i].truth.rotation) * 180 / M_PI);
        }
      }
    }
  }
  for (auto& ins : foray.patch().inserts) {
    Node n = ins.node;
    if (!canonicalize(n).ok()) throw bench::Error("a recorded node is not canonical");
    r.nodes.push_back(std::move(n));
  }
  r.added = r.nodes.size();
  return r;
}


struct MergeFigures {
  size_t a_nodes = 0, b_nodes = 0, bad_edges = 0, candidates = 0, pairs = 0, correct = 0, truth_pairs = 0,
         found = 0, near = 0, live = 0, next = 0, lost = 0, lost_superseded = 0;
  size_t reloc[3] = {0, 0, 0}, driving[3] = {0, 0, 0};  // frames of the next foray: a, b, the merge
  size_t reloc_keep_a = 0;  // relocalised by a's nodes and b's unpaired ones (γ always keeping a's)
  size_t reloc_seq[2] = {0, 0};  // by EBN in sequence: b's foray recorded on a's map, a's on b's
  double pct(size_t k) const { return next ? 100.0 * double(k) / double(next) : 0; }
  double precision() const { return pairs ? double(correct) / double(pairs) : 1.0; }
  double recall() const { return truth_pairs ? double(found) / double(truth_pairs) : 1.0; }
  void add(const MergeFigures& o) {
    a_nodes += o.a_nodes, b_nodes += o.b_nodes, bad_edges += o.bad_edges, candidates += o.candidates;
    pairs += o.pairs, correct += o.correct, truth_pairs += o.truth_pairs, found += o.found, live += o.live;
    near += o.near;
    next += o.next, lost += o.lost, lost_superseded += o.lost_superseded;
    for (int i = 0; i < 3; ++i) reloc[i] += o.reloc[i], driving[i] += o.driving[i];
    reloc_keep_a += o.reloc_keep_a;
    reloc_seq[0] += o.reloc_seq[0], reloc_seq[1] += o.reloc_seq[1];
  }
};

// The edges between a foray's own nodes that are more than 1 m off ground truth: what a false
// localisation of the robot against its own last experience leaves in its map.
size_t bad_edges(const std::vector<Node>& nodes) {
  std::map<Uuid, const Node*> by_id;
  for (const Node& n : nodes) by_id[n.id] = &n;
  size_t bad = 0;
  for (const Node& n : nodes)
    for (const Edge& e : n.edges) {
      auto it = by_id.find(e.to);
      if (it == by_id.end()) continue;
      Pose t = compose(inverse(truth_of(n)), truth_of(*it->second));
      bad += (e.pose.translation - t.translation).norm() > 1.0;
    }
  return bad;
}

// Two robots drive `street` (day, dusk) by EBN from nothing; Γ_M with the localiser merges
// their maps in a scratch repository (the real merge); a third foray (overcast) localises
// against a's map, b's and the merge.
MergeFigures merge_street(const world::World& w, const world::Renderer& renderer,
                          const std::shared_ptr<const Vocabulary>& vocab, const std::string& street, uint64_t seed,
                          bool keep) {
  MergeFigures out;
  Localiser none(vocab, FeatureParams{}, LocaliserParams{});
  std::map<Uuid, Node> nobody;
  world::ForayOptions oa, ob, oc;
  oa.street = ob.street = oc.street = street;
  oa.condition = "day";
  oa.seed = seed;
  ob.condition = "dusk";
  ob.seed = seed + 1;
  oc.condition = "overcast";
  oc.seed = seed + 2;
  const std::vector<Frame> fa = make_frames(w, renderer, none, oa), fb = make_frames(w, renderer, none, ob);
  ForayResult a = drive(none, nobody, fa, "robot-a", seed + 10, true);
  ForayResult b = drive(none, nobody, fb, "robot-b", seed + 11, true);
  out.a_nodes = a.nodes.size();
  out.b_nodes = b.nodes.size();
  out.bad_edges = bad_edges(a.nodes) + bad_edges(b.nodes);
  auto matcher = make_localiser_matcher(vocab);
  MatcherStats st;
  auto pairs = need(matcher->match(a.nodes, b.nodes, &st), "match");
  out.candidates = st.candidates;
  out.pairs = pairs.size();
  for (const MatchPair& m : pairs) {
    const Node &na = a.nodes[m.a], &nb = b.nodes[m.b];
    const Node& small_n = na.id < nb.id ? na : nb;
    const Node& great_n = na.id < nb.id ? nb : na;
    Pose est = compose(truth_of(small_n), m.pose);
    bool ok = pose_ok(est, truth_of(great_n));
    out.correct += ok;
    if (!ok) {
      Verification v = verify(node_view(great_n, *vocab, LocaliserParams{}), node_view(small_n, *vocab, LocaliserParams{}),
                              LocaliserParams{});
      fmt::print("  {} false pair: {} inliers of {} matches, score {:.3f}, pose {:.1f} m apart where the nodes are "
                 "{:.1f} m apart\n",
                 street, m.inliers, v.matches, m.score, m.pose.translation.norm(),
                 (truth_of(small_n).translation - truth_of(great_n).translation).norm());
    }
  }
  // Correct pairs are not all of nodes within 2 m and 10°: the two robots' headings differ.
  for (const MatchPair& m : pairs)
    out.near += (truth_of(a.nodes[m.a]).translation - truth_of(b.nodes[m.b]).translation).norm() <= 2.0;
  // Pairs ground truth says show one place: within 2 m and 10° (the localiser's own
  // tolerance), so that both nodes see mostly the same facades.
  for (size_t i = 0; i < a.nodes.size(); ++i)
    for (size_t j = 0; j < b.nodes.size(); ++j) {
      if (!pose_ok(truth_of(a.nodes[i]), truth_of(b.nodes[j]))) continue;
      ++out.truth_pairs;
      for (const MatchPair& m : pairs) out.found += m.a == i && m.b == j;
    }

  // The merged map, made by the real merge in a scratch repository.
  bench::TempDir tmp(keep);
  InitOptions io;
  std::ifstream vin(XMAP_DEFAULT_VOCABULARY, std::ios::binary);
  io.vocabulary.assign((std::istreambuf_iterator<char>(vin)), std::istreambuf_iterator<char>());
  io.format.features = FeatureParams{}.serialize();
  Repository repo = need(Repository::init(tmp / "r", io), "init");
  repo.set_durable(false);
  Oid root = need(repo.head(), "head");
  auto record = [&](const std::string& ref, const std::vector<Node>& nodes) {
    if (Status rs = repo.update_ref_for_test(ref, root); !rs.ok()) throw bench::Error(rs.message());
    repo.use_branch(ref);
    PatchInput p;
    size_t line = 1;
    for (const Node& n : nodes) p.inserts.push_back({n, line++});
    PatchOptions po;
    po.agent = ref.substr(11);
    po.time = 1;
    need(record_patch(repo, p, "bench", po), "record");
  };
  record("refs/heads/robot-a", a.nodes);
  record("refs/heads/robot-b", b.nodes);
  Oid theirs = need(repo.head(), "head b");
  repo.use_branch("refs/heads/robot-a");
  MergeOptions mo;
  mo.matcher = matcher.get();
  mo.commit.agent = "robot-a";
  mo.commit.time = 2;
  need(merge_into_head(repo, theirs, mo), "merge");
  Oid state = need(repo.read_commit(need(repo.head(), "head")), "commit").tree;
  Localiser la(vocab, FeatureParams{}, LocaliserParams{}), lb(vocab, FeatureParams{}, LocaliserParams{}),
      lm(vocab, FeatureParams{}, LocaliserParams{});
  for (const Node& n : a.nodes) la.add(n);
  for (const Node& n : b.nodes) lb.add(n);
  Status s = repo.for_each(state, EntryKind::node, [&](const Uuid&, const Oid& blob) -> Status {
    XMAP_ASSIGN(Node n, repo.read_node(blob));
    lm.add(n);
    ++out.live;
    return Status::Ok();
  });
  if (!s.ok()) throw bench::Error(s.message());
  // What a choice policy that knew the next foray is overcast, nearer day than dusk, could
  // keep: every node of a, and the nodes of b that no pair matched.
  Localiser lka(vocab, FeatureParams{}, LocaliserParams{});
  {
    std::vector<bool> paired(b.nodes.size());
    for (const MatchPair& m : pairs) paired[m.b] = true;
    for (const Node& n : a.nodes) lka.add(n);
    for (size_t j = 0; j < b.nodes.size(); ++j)
      if (!paired[j]) lka.add(b.nodes[j]);
  }
  auto next = make_frames(w, renderer, none, oc);
  for (const Frame& f : next) out.reloc_keep_a += lka.localise(f.view).ok;
  // No trade at all: the second robot records its foray by EBN on the first one's map, in
  // either order. EBN adds a node only where it cannot localise.
  for (int k = 0; k < 2; ++k) {
    const ForayResult& first = k ? b : a;
    Localiser seq(vocab, FeatureParams{}, LocaliserParams{});
    std::map<Uuid, Node> known;
    for (const Node& n : first.nodes) seq.add(n), known.emplace(n.id, n);
    ForayResult second = drive(seq, known, k ? fa : fb, k ? "robot-a" : "robot-b", seed + 12 + k, true);
    for (const Node& n : second.nodes) seq.add(n);
    for (const Frame& f : next) out.reloc_seq[k] += seq.localise(f.view).ok;
  }
  out.next = next.size();
  const Localiser* maps[3] = {&la, &lb, &lm};
  std::vector<std::optional<Uuid>> by_a(next.size());  // the node a's map localised each frame at
  for (int k = 0; k < 3; ++k) {
    ExperienceOptions eo;
    eo.record = false;
    Foray fo(*maps[k], eo);
    for (size_t i = 0; i < next.size(); ++i) {
      Localisation l = maps[k]->localise(next[i].view);
      out.reloc[k] += l.ok;
      if (k == 0 && l.ok) by_a[i] = l.node;
      if (k == 2 && !l.ok && by_a[i]) {
        ++out.lost;  // a's map localised the frame, the merge does not
        out.lost_superseded += !lm.contains(*by_a[i]);
      }
      ForayFrame f;
      f.view = next[i].view;
      if (i) f.odometry = next[i].odometry;
      out.driving[k] += fo.step(std::move(f)).localisation.ok;
    }
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    bench::Args args = bench::parse_args(argc, argv, "bench_localise [FORAYS [N1 [N2 [STREETS]]]] [--keep]", 4);
    const size_t forays = args.size(0, 10), n1 = args.size(1, 1000), n2 = args.size(2, 20000);
    const size_t street_count = args.size(3, 9);
    bool pass = true;
    auto vocab = load_vocabulary();
    auto t0 = Clock::now();
    world::World w = need(world::World::make({}), "world make");
    world::Renderer renderer(w);
    Localiser map(vocab, FeatureParams{}, LocaliserParams{});
    std::map<Uuid, Node> known;
    fmt::print("world: {} streets, made in {:.1f} s\n", w.streets().size(), since(t0));

    // ---- ebn
    const std::string street = "ST-ANNES";
    const char* conditions[] = {"day", "dusk", "night", "rain", "fog", "day", "dusk", "night", "rain", "fog"};
    fmt::print("\n## EBN on {}: {} forays, conditions repeating after 5\n", street, forays);
    fmt::print("foray condition  frames localised success added map  false/judged\n");
    size_t all_frames = 0, all_judged = 0, all_false = 0;
    std::vector<double> success, sizes;
    double render_s = 0, extract_s = 0;
    for (size_t k = 0; k < forays; ++k) {
      world::ForayOptions o;
      o.street = street;
      o.condition = conditions[k % 10];
      o.seed = 100 + k;
      auto frames = make_frames(w, renderer, map, o, &render_s, &extract_s);
      ForayResult r = drive(map, known, frames, "robot", 1000 + k, true);
      for (const Node& n : r.nodes) {
        map.add(n);
        known.emplace(n.id, n);
      }
      all_frames += r.frames;
      all_judged += r.judged;
      all_false += r.false_loc;
      success.push_back(double(r.localised) / double(r.frames));
      sizes.push_back(double(map.size()));
      fmt::print("{:5} {:9} {:6} {:9} {:6.1f}% {:5} {:4} {}/{}\n", k + 1, o.condition, r.frames, r.localised,
                 100 * success.back(), r.added, map.size(), r.false_loc, r.judged);
    }
    double fl = all_frames ? double(all_false) / double(all_frames) : 0;
    fmt::print("false localisations: {} of {} frames ({:.3f}%), target < 0.1%\n", all_false, all_frames, 100 * fl);
    pass &= fl < 0.001;
    if (forays >= 10) {
      bool rises = success[9] > success[0] && success[5] >= success[0];
      bool stops = sizes[9] - sizes[8] <= 0.25 * (sizes[4] - sizes[3] + 1) + 1 || sizes[9] - sizes[8] < sizes[1] - sizes[0];
      fmt::print("success rises with forays: {} ({:.1f}% first, {:.1f}% last); map growth second lap vs first: "
                 "{} vs {} nodes\n",
                 rises ? "yes" : "no", 100 * success[0], 100 * success[9], sizes[9] - sizes[4], sizes[4]);
      pass &= rises && stops;
    }
    {
      std::ofstream csv("bench_localise_ebn.csv");
      csv << "foray,condition,success,map_nodes\n";
      for (size_t k = 0; k < success.size(); ++k)
        csv << k + 1 << "," << conditions[k % 10] << "," << success[k] << "," << sizes[k] << "\n";
      fmt::print("wrote bench_localise_ebn.csv\n");
      // The figure: success rate against the map as it stood, and the map's size, by foray.
      xmap::cli::Context ctx;
      auto gp = xmap::cli::find_gnuplot(ctx);
      if (!gp.ok()) throw bench::Error(gp.status().message());
      xmap::cli::Plot plot;
      plot.title = fmt::format("EBN on {}: {} forays, conditions {} repeating", street, forays,
                               "day dusk night rain fog");
      plot.x.label = "foray";
      plot.y.label = "localised frames (%), map nodes";
      plot.y.min = 0;
      xmap::cli::PlotSeries rate{"localised against the map as it stood (%)", xmap::cli::PlotKind::linespoints, {}, {}, {}, ""};
      xmap::cli::PlotSeries size{"map nodes", xmap::cli::PlotKind::linespoints, {}, {}, {}, ""};
      for (size_t k = 0; k < success.size(); ++k) {
        rate.x.push_back(double(k + 1));
        rate.y.push_back(100 * success[k]);
        size.x.push_back(double(k + 1));
        size.y.push_back(sizes[k]);
      }
      plot.series = {rate, size};
      plot.key = "bottom right";
      if (Status ps = xmap::cli::render_png(*gp, plot, "bench_localise_ebn.png"); !ps.ok())
        throw bench::Error(ps.message());
      fmt::print("wrote bench_localise_ebn.png\n");
    }
    // Never-seen places: another street, and the pedestrians of vtest.avi.
    {
      world::ForayOptions o;
      o.street = "BEVINGTON";
      o.condition = "day";
      o.seed = 7;
      auto frames = make_frames(w, renderer, map, o);
      ForayResult r = drive(map, known, frames, "stranger", 1, false);
      size_t vt = 0, vt_loc = 0;
      auto src = need(open_frames("/usr/share/doc/opencv-doc/examples/data/vtest.avi"), "vtest.avi (opencv-doc)");
      cv::Mat g;
      std::string name;
      for (size_t i = 0;; ++i) {
        bool more = need(src->next(&g, &name), "vtest.avi");
        if (!more) break;
        if (i % 4) continue;
        ++vt;
        vt_loc += map.localise(map.make_view(g, Intrinsics::guess(g.cols, g.rows), nullptr, nullptr)).ok;
      }
      fmt::print("never seen: BEVINGTON {} of {} frames localised, vtest.avi {} of {}; target 0\n", r.localised,
                 r.frames, vt_loc, vt);
      pass &= r.localised == 0 && vt_loc == 0;
    }
    fmt::print("render {:.2f} ms/frame, extract {:.2f} ms/frame (one core each)\n",
               1e3 * render_s / double(all_frames), 1e3 * extract_s / double(all_frames));

    // ---- speed: pre-rendered frames, then extract + query + verify pipelined on every core
    {
      world::ForayOptions o;
      o.street = street;
      o.condition = "overcast";
      o.seed = 4242;
      world::Foray f = need(world::plan_foray(w, o), "plan");
      std::vector<cv::Mat> imgs;
      for (int lap = 0; lap < 2; ++lap)
        for (size_t i = 0; i < f.frames.size(); ++i) imgs.push_back(renderer.render(f, i));
      Intrinsics k = fleet::intrinsics_of(renderer.camera());
      std::atomic<int64_t> ext{0};
      double query = 0, verify_ms = 0;
      size_t ok = 0;
      auto t1 = Clock::now();
      std::function<std::optional<View>(size_t)> make = [&](size_t i) -> std::optional<View> {
        auto a = Clock::now();
        View v = map.make_view(imgs[i], k, nullptr, nullptr);
        ext += std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - a).count();
        return v;
      };
      std::function<bool(size_t, View&&)> consume = [&](size_t, View&& v) {
        Localisation l = map.localise(v);
        query += l.timing.query_ms;
        verify_ms += l.timing.verify_ms;
        ok += l.ok;
        return true;
      };
      pipeline<View>(imgs.size(), cores(), 2 * cores(), make, consume);
      double wall = since(t1);
      double fps = double(imgs.size()) / wall;
      fmt::print("\n## speed: {} frames 640x480, 1000 ORB features, {} cores (queries without depth, PnP on the map's landmarks)\n",
                 imgs.size(), cores());
      fmt::print("extract {:.2f} ms, query {:.2f} ms, verify {:.2f} ms per frame; localised {}\n",
                 1e-6 * double(ext) / double(imgs.size()), query / double(imgs.size()), verify_ms / double(imgs.size()),
                 ok);
      fmt::print("end to end: {:.1f} frames/s (target >= 64)\n", fps);
      pass &= fps >= 64;
    }

    // ---- scale: the same queries against N1 and N2 nodes
    {
      fmt::print("\n## scale: localisation time against {} and {} nodes\n", n1, n2);
      std::vector<Node> pool;
      for (const auto& [id, n] : known) pool.push_back(n);
      // Distractors: frames of every other street, until the bigger map is full.
      uint64_t seed = 1;
      auto t2 = Clock::now();
      std::mt19937_64 ids(99);
      while (pool.size() < n2) {
        for (const auto& s : w.streets()) {
          if (s.name == street || pool.size() >= n2) continue;
          world::ForayOptions o;
          o.street = s.name;
          o.condition = conditions[seed % 10];
          o.seed = 5000 + seed++;
          o.spacing = 0.5;
          o.frames = std::min<size_t>(n2 - pool.size(), 2000);
          for (Frame& fr : make_frames(w, renderer, map, o)) {
            Node n;
            n.id = Uuid::random(ids);
            n.descriptors = to_descriptors(fr.view.features);
            n.keypoints = fr.view.features.keypoints;
            set_node_intrinsics(n, fleet::intrinsics_of(renderer.camera()));
            pool.push_back(std::move(n));
            if (pool.size() >= n2) break;
          }
        }
      }
      fmt::print("built {} nodes in {:.0f} s\n", pool.size(), since(t2));
      Localiser small(vocab, FeatureParams{}, LocaliserParams{}), big(vocab, FeatureParams{}, LocaliserParams{});
      for (size_t i = 0; i < pool.size(); ++i) {
        if (i < n1) small.add(pool[i]);
        big.add(pool[i]);
      }
      world::ForayOptions o;
      o.street = street;
      o.condition = "dusk";
      o.seed = 777;
      auto queries = make_frames(w, renderer, map, o);
      double qms = 0, vms = 0;
      size_t verified = 0;
      auto time_on = [&](const Localiser& l, size_t* ok) {
        qms = vms = 0;
        verified = 0;
        auto t = Clock::now();
        for (const Frame& q : queries) {
          Localisation loc = l.localise(q.view);
          *ok += loc.ok;
          qms += loc.timing.query_ms;
          vms += loc.timing.verify_ms;
          verified += loc.candidates;
        }
        return since(t) / double(queries.size());
      };
      size_t ok1 = 0, ok2 = 0;
      time_on(small, &ok1);  // warm
      ok1 = 0;
      double s1 = time_on(small, &ok1);
      double q1 = qms, v1 = vms;
      size_t c1 = verified;
      double s2 = time_on(big, &ok2);
      const double nq = double(queries.size());
      fmt::print("query {:.2f} / {:.2f} ms, verify {:.2f} / {:.2f} ms a frame (small / big); candidates verified "
                 "{:.2f} / {:.2f} a frame, {:.2f} / {:.2f} ms each\n",
                 q1 / nq, qms / nq, v1 / nq, vms / nq, double(c1) / nq, double(verified) / nq,
                 c1 ? v1 / double(c1) : 0.0, verified ? vms / double(verified) : 0.0);
      // Driving: the same frames as a foray (EBN without recording), so the last node and its
      // neighbours are verified first and the index serves only when they fail.
      auto drive_time = [&](const Localiser& l, size_t* ok) {
        ExperienceOptions eo;
        eo.record = false;
        Foray fo(l, eo);
        auto t = Clock::now();
        for (size_t i = 0; i < queries.size(); ++i) {
          ForayFrame f;
          f.view = queries[i].view;
          if (i) f.odometry = queries[i].odometry;
          *ok += fo.step(std::move(f)).localisation.ok;
        }
        return since(t) / double(queries.size());
      };
      size_t dk1 = 0, dk2 = 0;
      double d1 = drive_time(small, &dk1), d2 = drive_time(big, &dk2);
      fmt::print("driving: {:.2f} ms a frame against {} nodes ({} localised), {:.2f} ms against {} ({} localised); "
                 "ratio {:.2f}\n",
                 1e3 * d1, small.size(), dk1, 1e3 * d2, big.size(), dk2, d2 / d1);
      double ratio = s2 / s1;
      fmt::print("{} nodes: {:.2f} ms a query ({} of {} localised)\n", small.size(), 1e3 * s1, ok1, queries.size());
      fmt::print("{} nodes: {:.2f} ms a query ({} of {} localised)\n", big.size(), 1e3 * s2, ok2, queries.size());
      fmt::print("ratio: {:.2f} relocalising from nothing, {:.2f} driving (target <= 2)\n", ratio, d2 / d1);
      pass &= ratio <= 2.0;
    }

    // ---- merge: two robots on each street, Γ_M with this localiser
    {
      // LocaliserParams::pair_inlier_ratio was chosen on the first five streets; the other
      // four were held out until then, and are reported apart.
      const char* streets[] = {"ST-ANNES", "BEVINGTON", "RHODES",  "BLACKHALL", "TRINITY",
                               "OBSERVATORY", "ORI", "BROAD", "MATERIALS"};
      const size_t chosen_on = 5;
      fmt::print("\n## merge: two robots' forays of a street (day, dusk) under Γ_M with the localiser; the next "
                 "foray (overcast) against robot a's map, b's and the merge\n");
      fmt::print("street      nodes a+b  bad edges  candidates pairs correct  truth found  live   "
                 "relocalising a/b/merge      driving a/b/merge\n");
      MergeFigures sets[2];
      for (size_t i = 0; i < std::size(streets); ++i) {
        if (i >= street_count) break;
        MergeFigures m = merge_street(w, renderer, vocab, streets[i], 11 + 3 * i, args.keep);
        fmt::print("{:11} {:4}+{:<4} {:9} {:11} {:5} {:7} {:6} {:5} {:5}   {:5.1f} {:5.1f} {:5.1f} %      {:5.1f} "
                   "{:5.1f} {:5.1f} %\n",
                   streets[i], m.a_nodes, m.b_nodes, m.bad_edges, m.candidates, m.pairs, m.correct, m.truth_pairs,
                   m.found, m.live, m.pct(m.reloc[0]), m.pct(m.reloc[1]), m.pct(m.reloc[2]), m.pct(m.driving[0]),
                   m.pct(m.driving[1]), m.pct(m.driving[2]));
        sets[i >= chosen_on].add(m);
      }
      MergeFigures all = sets[0];
      all.add(sets[1]);
      const char* names[3] = {"the first five streets", "the four held out", "all nine"};
      const MergeFigures* figures[3] = {&sets[0], &sets[1], &all};
      for (int k = 0; k < 3; ++k) {
        const MergeFigures& f = *figures[k];
        fmt::print("{}: {} pairs, {} correct ({} of nodes within 2 m by ground truth): precision {:.1f}%; recall {:.1f}% of {} pairs within 2 m / 10 degrees; "
                   "{} map edges more than 1 m off; the next foray relocalising {:.1f}% / {:.1f}% / {:.1f}% "
                   "(a / b / merge), driving {:.1f}% / {:.1f}% / {:.1f}%; of the {} frames a localises and the merge "
                   "does not, a's node was superseded at {}; keeping a's node of every pair would relocalise "
                   "{:.1f}%; EBN recording b's foray on a's map, a's on b's: {:.1f}% / {:.1f}%\n",
                   names[k], f.pairs, f.correct, f.near, 100 * f.precision(), 100 * f.recall(), f.truth_pairs, f.bad_edges,
                   f.pct(f.reloc[0]), f.pct(f.reloc[1]), f.pct(f.reloc[2]), f.pct(f.driving[0]), f.pct(f.driving[1]),
                   f.pct(f.driving[2]), f.lost, f.lost_superseded, f.pct(f.reloc_keep_a),
                   f.pct(f.reloc_seq[0]), f.pct(f.reloc_seq[1]));
      }
      fmt::print("targets: precision >= 99%: {}; the merge localises the next foray at least as well as either map "
                 "alone: {}\n",
                 all.precision() >= 0.99 ? "yes" : "no",
                 all.reloc[2] >= std::max(all.reloc[0], all.reloc[1]) ? "yes" : "no");
      pass &= all.precision() >= 0.99 && all.reloc[2] >= std::max(all.reloc[0], all.reloc[1]);
    }
    fmt::print("\n{}\n", pass ? "PASS" : "FAIL");
    return pass ? bench::kExitPass : bench::kExitFail;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_localise: %s\n", e.what());
    return bench::kExitError;
  }
}
