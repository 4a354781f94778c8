#include "xmap/merge/merge.h"

#include <gtest/gtest.h>

#include <set>

#include "test_util.h"
#include "xmap/merge/fsck.h"
#include "xmap/merge/simulate.h"
#include "xmap/model/codec.h"
#include "places.h"

namespace xmap {
namespace {

// A fleet simulated as branches of one scratch repository: robots share the object store, so a
// trade needs no transport, and only the merge itself is under test.
class Fleet {
 public:
  Fleet(const std::string& path, size_t robots, Choice choice = Choice::inliers)
      : repo_(std::move(Repository::init(path, InitOptions{Format{1, 2, choice, {}, {}}, {}, ""}).value())) {
    repo_.set_durable(false);
    Oid root = *repo_.head();
    for (size_t r = 0; r < robots; ++r) {
      std::string ref = branch(r);
      EXPECT_TRUE(repo_.update_ref_for_test(ref, root).ok());
    }
  }
  ~Fleet() { repo_.set_durable(true); }

  static std::string branch(size_t r) { return "refs/heads/robot" + std::to_string(r); }
  Repository& on(size_t r) {
    repo_.use_branch(branch(r));
    return repo_;
  }
  Oid state(size_t r) { return on(r).read_commit(*on(r).head())->tree; }
  std::set<Uuid> live(size_t r) {
    std::set<Uuid> out;
    EXPECT_TRUE(on(r).for_each(state(r), EntryKind::node, [&](const Uuid& id, const Oid&) {
                       out.insert(id);
                       return Status::Ok();
                     }).ok());
    return out;
  }
  Status trade(size_t into, size_t from, MergePolicy policy = MergePolicy::union_) {
    auto r = trade_result(into, from, policy);
    return r.status();
  }
  Result<MergeResult> trade_result(size_t into, size_t from, MergePolicy policy) {
    Oid theirs = *on(from).head();
    MergeOptions o;
    o.policy = policy;
    o.commit.agent = "robot" + std::to_string(into);
    if (policy == MergePolicy::union_) expect_tree_merge_agrees(into, theirs, o);
    return merge_into_head(on(into), theirs, o);
  }
  // Γ∪'s structural fast path (both sides only added nodes) must give the general merge's
  // tree and counts, whenever it applies.
  void expect_tree_merge_agrees(size_t into, const Oid& theirs, MergeOptions o) {
    Repository& repo = on(into);
    Oid ours = *repo.head();
    auto base = repo.merge_base(ours, theirs);
    ASSERT_TRUE(base.ok());
    if (!*base || **base == ours || **base == theirs) return;
    Oid b = repo.read_commit(**base)->tree, x = repo.read_commit(ours)->tree, y = repo.read_commit(theirs)->tree;
    auto fast_batch = repo.begin_write();
    auto fast = merge_states(repo, *fast_batch, b, x, y, o);
    o.tree_merge = false;
    auto slow_batch = repo.begin_write();
    auto slow = merge_states(repo, *slow_batch, b, x, y, o);
    ASSERT_TRUE(fast.ok() && slow.ok());
    EXPECT_EQ(fast->tree, slow->tree);
    EXPECT_EQ(fast->stats.inserted, slow->stats.inserted);
    EXPECT_EQ(fast->stats.deleted, slow->stats.deleted);
    EXPECT_FALSE(slow->tree_merge);
    tree_merges += fast->tree_merge;
    general_merges += !fast->tree_merge;
  }
  size_t tree_merges = 0, general_merges = 0;
  // Copies robot `from`'s branch to robot `to`.
  void clone(size_t to, size_t from) { EXPECT_TRUE(on(to).update_ref_for_test(branch(to), *on(from).head()).ok()); }

 private:
  Repository repo_;
};

PatchOptions opts(size_t robot) {
  PatchOptions o;
  o.agent = "robot" + std::to_string(robot);
  return o;
}

MergeOptions union_options() {
  MergeOptions o;
  o.policy = MergePolicy::union_;
  return o;
}

TEST(Merge, UnionIsSymmetricAndIdempotent) {
  testing::TempDir d;
  Fleet fleet(d.path() + "/r", 4);
  std::mt19937_64 rng(21);
  std::vector<Uuid> ids[2];
  for (size_t r = 0; r < 2; ++r) {
    PatchInput p;
    for (int i = 0; i < 5; ++i) {
      Node n = testing::make_node(rng, 2, 0);
      ASSERT_TRUE(canonicalize(n).ok());
      ids[r].push_back(n.id);
      p.inserts.push_back({n, size_t(i + 1)});
    }
    ASSERT_TRUE(record_patch(fleet.on(r), p, "in", opts(r)).ok());
  }
  // robot1 learns robot0's nodes, deletes one of them and records more: the two have diverged,
  // and robot1's tombstone must beat robot0's live copy on both sides.
  ASSERT_TRUE(fleet.trade(1, 0).ok());
  PatchInput del;
  del.deletes = {{ids[0][0], 1}};
  ASSERT_TRUE(record_patch(fleet.on(1), del, "in", opts(1)).ok());
  PatchInput more;
  Node extra = testing::make_node(rng, 2, 0);
  ASSERT_TRUE(canonicalize(extra).ok());
  more.inserts = {{extra, 1}};
  ASSERT_TRUE(record_patch(fleet.on(0), more, "in", opts(0)).ok());

  // robots 2 and 3 start as copies of 0 and 1 and merge the other way round.
  ASSERT_TRUE(fleet.on(2).update_ref_for_test(Fleet::branch(2), *fleet.on(0).head()).ok());
  ASSERT_TRUE(fleet.on(3).update_ref_for_test(Fleet::branch(3), *fleet.on(1).head()).ok());
  ASSERT_TRUE(fleet.trade(2, 1).ok());  // A into B ...
  ASSERT_TRUE(fleet.trade(3, 0).ok());  // ... and B into A
  EXPECT_EQ(fleet.state(2), fleet.state(3));
  EXPECT_NE(*fleet.on(2).head(), *fleet.on(3).head());  // two merge commits, one state
  EXPECT_EQ(fleet.live(2).count(ids[0][0]), 0u);
  EXPECT_EQ(fleet.live(2).count(extra.id), 1u);
  EXPECT_EQ(fleet.live(2).size(), 10u);

  // Idempotence: re-merging what is already in is a no-op, in both directions.
  Oid head2 = *fleet.on(2).head(), head3 = *fleet.on(3).head();
  auto again = merge_into_head(fleet.on(2), *fleet.on(1).head(), union_options());
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->kind, MergeResult::Kind::up_to_date);
  EXPECT_EQ(*fleet.on(2).head(), head2);
  ASSERT_TRUE(fleet.trade(3, 0).ok());
  EXPECT_EQ(*fleet.on(3).head(), head3);
}

TEST(Merge, FastForwardCountsWhatItBrings) {
  testing::TempDir d;
  Fleet fleet(d.path() + "/r", 2);
  std::mt19937_64 rng(5);
  PatchInput p;
  std::vector<Uuid> ids;
  for (int i = 0; i < 4; ++i) {
    Node n = testing::make_node(rng, 2, 0);
    ASSERT_TRUE(canonicalize(n).ok());
    ids.push_back(n.id);
    p.inserts.push_back({n, size_t(i + 1)});
  }
  // robot1 has nothing of its own: each merge of robot0's branch is a fast-forward.
  auto expect_fast_forward = [&](size_t inserted, size_t deleted) {
    auto r = fleet.trade_result(1, 0, MergePolicy::union_);
    ASSERT_TRUE(r.ok()) << r.status().message();
    EXPECT_EQ(r->kind, MergeResult::Kind::fast_forward);
    EXPECT_EQ(r->stats.inserted, inserted);
    EXPECT_EQ(r->stats.deleted, deleted);
  };
  ASSERT_TRUE(record_patch(fleet.on(0), p, "in", opts(0)).ok());
  expect_fast_forward(4, 0);
  PatchInput del;
  del.deletes = {{ids[2], 1}};
  ASSERT_TRUE(record_patch(fleet.on(0), del, "in", opts(0)).ok());
  expect_fast_forward(0, 1);
}

// Randomised commutation verification (Section IV-G) on the real merge: robots record and
// delete at random and trade in random pairs, with some trades dropped; once everyone has
// traded with everyone, all states are one, and it is exactly the union of what was recorded
// minus what was deleted. Seeds are printed on failure.
TEST(Merge, ConvergesUnderRandomSchedules) {
  const char* env = std::getenv("XMAP_PROPERTY_SCHEDULES");
  const int schedules = env ? std::atoi(env) : 1000;
  testing::TempDir d;
  size_t tree_merges = 0, general_merges = 0;
  for (int s = 0; s < schedules; ++s) {
    uint64_t seed = 1000 + uint64_t(s);
    SCOPED_TRACE("seed " + std::to_string(seed));
    std::mt19937_64 rng(seed);
    size_t robots = 2 + rng() % 4;
    Fleet fleet(d.path() + "/f" + std::to_string(s), robots);
    std::set<Uuid> inserted, deleted;
    std::vector<std::vector<Uuid>> mine(robots);
    for (int step = 0; step < 12; ++step) {
      size_t r = rng() % robots;
      if (rng() % 3 == 0) {
        size_t other = rng() % robots;
        if (other != r && rng() % 5) {  // one trade in five is dropped
          ASSERT_TRUE(fleet.trade(r, other).ok());
        }
        continue;
      }
      PatchInput p;
      size_t line = 0;
      std::set<Uuid> live = fleet.live(r);
      if (!live.empty() && rng() % 3 == 0) {
        auto it = live.begin();
        std::advance(it, rng() % live.size());
        p.deletes.push_back({*it, ++line});
        deleted.insert(*it);
      }
      for (int k = int(rng() % 3); k >= 0; --k) {
        Node n = testing::make_node(rng, 1, 0);
        if (!live.empty() && rng() % 2) n.edges.push_back(Edge{*live.begin(), EdgeKind::odometry, {}, std::nullopt});
        n.agent = "robot" + std::to_string(r);
        ASSERT_TRUE(canonicalize(n).ok());
        p.inserts.push_back({n, ++line});
        inserted.insert(n.id);
      }
      ASSERT_TRUE(record_patch(fleet.on(r), p, "in", opts(r)).ok());
    }
    // Everyone trades with everyone, in a random order, twice round: after the first round some
    // robot holds everything, after the second everyone does.
    for (int round = 0; round < 2; ++round) {
      std::vector<std::pair<size_t, size_t>> pairs;
      for (size_t a = 0; a < robots; ++a)
        for (size_t b = 0; b < robots; ++b)
          if (a != b) pairs.emplace_back(a, b);
      std::shuffle(pairs.begin(), pairs.end(), rng);
      for (auto [a, b] : pairs) ASSERT_TRUE(fleet.trade(a, b).ok());
    }
    std::set<Uuid> expected;
    std::set_difference(inserted.begin(), inserted.end(), deleted.begin(), deleted.end(),
                        std::inserter(expected, expected.end()));
    for (size_t r = 0; r < robots; ++r) {
      EXPECT_EQ(fleet.state(r), fleet.state(0)) << "robot " << r;
      EXPECT_EQ(fleet.live(r), expected) << "robot " << r;
    }
    auto report = fsck_state(fleet.on(0), fleet.state(0));
    ASSERT_TRUE(report.ok());
    for (const auto& pr : report->problems) ADD_FAILURE() << pr.id << " " << pr.object << ": " << pr.message;
    tree_merges += fleet.tree_merges;
    general_merges += fleet.general_merges;
    if (::testing::Test::HasFailure()) break;
  }
  // Both paths ran, and agreed every time (expect_tree_merge_agrees).
  EXPECT_GT(tree_merges, 0u);
  EXPECT_GT(general_merges, 0u);
  std::printf("Γ∪ merges: %zu structural, %zu general\n", tree_merges, general_merges);
}

// ---- Γ_M ----

void expect_clean(Repository& repo, const Oid& state) {
  auto report = fsck_state(repo, state);
  ASSERT_TRUE(report.ok()) << report.status().message();
  for (const auto& pr : report->problems) ADD_FAILURE() << pr.id << " " << pr.object << ": " << pr.message;
}

TEST(Matcher, AcceptsViewsOfOnePlaceAndRecoversTheirPose) {
  std::mt19937_64 rng(5);
  testing::Place place = testing::make_place(rng, 600);
  Pose ta, tb;
  Node a = testing::make_view(rng, place, {}, "robot1", &ta);
  Node b = testing::make_view(rng, place, {.offset = 50}, "robot2", &tb);
  DescriptorMatcherParams p;
  auto ab = verify_pair(a, b, p);
  ASSERT_TRUE(ab.has_value());
  auto ba = verify_pair(b, a, p);
  ASSERT_TRUE(ba.has_value());
  // One verdict for the pair, bit for bit, whichever way round it is asked.
  EXPECT_EQ(ab->score, ba->score);
  EXPECT_EQ(ab->inliers, ba->inliers);
  EXPECT_EQ(ab->pose, ba->pose);
  EXPECT_GT(ab->inliers, 300u);
  // The pose is the greater id's in the smaller's frame: compare with ground truth.
  const Pose& t_small = a.id < b.id ? ta : tb;
  const Pose& t_great = a.id < b.id ? tb : ta;
  Pose truth = compose(inverse(t_small), t_great);
  EXPECT_LT((ab->pose.translation - truth.translation).norm(), 0.02);
  EXPECT_LT(ab->pose.rotation.angularDistance(truth.rotation), 0.005);

  // Another place, or a view that shares too little of the strip, is refused.
  testing::Place elsewhere = testing::make_place(rng, 600);
  Node c = testing::make_view(rng, elsewhere, {}, "robot2");
  EXPECT_FALSE(verify_pair(a, c, p).has_value());
  Node d = testing::make_view(rng, place, {.features = 500, .offset = 490}, "robot2");
  EXPECT_FALSE(verify_pair(a, d, p).has_value());

  // The indexed matcher finds the pairs verify_pair accepts, and only those.
  auto matcher = make_descriptor_matcher(p);
  std::vector<Node> left{a, c}, right{b, d};
  MatcherStats st;
  auto pairs = matcher->match(left, right, &st);
  ASSERT_TRUE(pairs.ok());
  ASSERT_EQ(pairs->size(), 1u);
  EXPECT_EQ((*pairs)[0].a, 0u);
  EXPECT_EQ((*pairs)[0].b, 0u);
}

// Two robots map the same three places; Γ_M keeps one node of each place, the one γ ranks
// higher, and merging either way gives one state.
TEST(Merge, MatchSupersedesTheLesserViewOfEachPlace) {
  testing::TempDir d;
  Fleet fleet(d.path() + "/r", 4);
  std::mt19937_64 rng(8);
  std::vector<testing::Place> places;
  for (int i = 0; i < 3; ++i) places.push_back(testing::make_place(rng, 500));
  std::vector<Node> views[2];
  for (size_t r = 0; r < 2; ++r) {
    PatchInput p;
    for (size_t i = 0; i < places.size(); ++i) {
      Node n = testing::make_view(rng, places[i], {.inliers = double(100 + 10 * r + i)}, "robot" + std::to_string(r));
      if (i) n.edges.push_back(Edge{views[r].back().id, EdgeKind::odometry, {}, std::nullopt});
      ASSERT_TRUE(canonicalize(n).ok());
      views[r].push_back(n);
      p.inserts.push_back({n, i + 1});
    }
    ASSERT_TRUE(record_patch(fleet.on(r), p, "in", opts(r)).ok());
  }
  fleet.clone(2, 0);
  fleet.clone(3, 1);
  auto m = fleet.trade_result(2, 1, MergePolicy::match);
  ASSERT_TRUE(m.ok()) << m.status().message();
  EXPECT_EQ(m->stats.matched, 3u);
  EXPECT_EQ(m->stats.superseded, 3u);
  ASSERT_TRUE(fleet.trade(3, 0, MergePolicy::match).ok());
  EXPECT_EQ(fleet.state(2), fleet.state(3));
  // robot1's views have more VO inliers: they survive; robot0's are superseded by them.
  std::set<Uuid> expected;
  for (const Node& n : views[1]) expected.insert(n.id);
  EXPECT_EQ(fleet.live(2), expected);
  for (size_t i = 0; i < views[0].size(); ++i) {
    auto tomb = fleet.on(2).entry(fleet.state(2), EntryKind::tombstone, views[0][i].id);
    ASSERT_TRUE(tomb.ok() && tomb->has_value());
    auto t = fleet.on(2).read_tombstone(**tomb);
    ASSERT_TRUE(t.ok() && t->superseded);
    EXPECT_EQ(t->superseded->by, views[1][i].id);
  }
  expect_clean(fleet.on(2), fleet.state(2));
  // The merge commit records its decisions.
  auto commit = fleet.on(2).read_commit(*fleet.on(2).head());
  ASSERT_TRUE(commit.ok());
  RecordedMerge rec = parse_merge_message(commit->message);
  EXPECT_EQ(rec.matches.size(), 3u);
  EXPECT_EQ(rec.decisions.size(), 3u);
  EXPECT_EQ(commit->trailer("Xmap-Policy"), "match");
  // Idempotence: merging again changes nothing.
  auto again = fleet.trade_result(2, 3, MergePolicy::match);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(fleet.state(2), fleet.state(3));
}

// Randomised commutation verification under Γ_M: robots view random windows of a few places
// (so matches are not transitive), delete now and then, and trade at random with some trades
// dropped. Once all have traded, every robot holds one state, fsck (which re-checks the rule)
// is clean, and no place that was viewed by a node nobody deleted is left without a live node.
void run_match_schedules(Choice choice, int schedules, uint64_t first_seed) {
  testing::TempDir d;
  size_t superseded_total = 0, revived_total = 0;
  for (int s = 0; s < schedules; ++s) {
    uint64_t seed = first_seed + uint64_t(s);
    SCOPED_TRACE("seed " + std::to_string(seed) + " choice " + choice_name(choice));
    std::mt19937_64 rng(seed);
    size_t robots = 2 + rng() % 3;
    Fleet fleet(d.path() + "/f" + std::to_string(s), robots, choice);
    std::vector<testing::Place> places;
    for (int i = 0; i < 3; ++i) places.push_back(testing::make_place(rng, 900));
    std::map<Uuid, size_t> place_of;
    std::set<Uuid> deleted;
    for (int step = 0; step < 14; ++step) {
      size_t r = rng() % robots;
      if (rng() % 3 == 0) {
        size_t other = rng() % robots;
        if (other != r && rng() % 5) {
          auto t = fleet.trade(r, other, MergePolicy::match);
          ASSERT_TRUE(t.ok()) << t.message();
        }
        continue;
      }
      PatchInput p;
      size_t line = 0;
      std::set<Uuid> live = fleet.live(r);
      if (!live.empty() && rng() % 4 == 0) {
        auto it = live.begin();
        std::advance(it, rng() % live.size());
        p.deletes.push_back({*it, ++line});
        deleted.insert(*it);
      } else if (!live.empty() && choice == Choice::memory && rng() % 2) {
        auto it = live.begin();
        std::advance(it, rng() % live.size());
        p.visits.push_back({*it, 1 + rng() % 5, ++line});
      }
      for (int k = int(rng() % 2); k >= 0; --k) {
        size_t place = rng() % places.size();
        testing::ViewOptions o;
        o.features = 300;
        o.offset = rng() % 600;
        o.inliers = double(rng() % 4);  // ties are common: the UUID decides them
        Node n = testing::make_view(rng, places[place], o, "robot" + std::to_string(r));
        ASSERT_TRUE(canonicalize(n).ok());
        place_of[n.id] = place;
        p.inserts.push_back({n, ++line});
      }
      auto rec = record_patch(fleet.on(r), p, "in", opts(r));
      ASSERT_TRUE(rec.ok()) << rec.status().message();
    }
    for (int round = 0; round < 2; ++round) {
      std::vector<std::pair<size_t, size_t>> pairs;
      for (size_t a = 0; a < robots; ++a)
        for (size_t b = 0; b < robots; ++b)
          if (a != b) pairs.emplace_back(a, b);
      std::shuffle(pairs.begin(), pairs.end(), rng);
      for (auto [a, b] : pairs) {
        auto t = fleet.trade_result(a, b, MergePolicy::match);
        ASSERT_TRUE(t.ok()) << t.status().message();
        superseded_total += t->stats.superseded;
        revived_total += t->stats.revived;
      }
    }
    for (size_t r = 0; r < robots; ++r) EXPECT_EQ(fleet.state(r), fleet.state(0)) << "robot " << r;
    expect_clean(fleet.on(0), fleet.state(0));
    std::set<size_t> covered, viewed;
    for (const auto& [id, place] : place_of)
      if (!deleted.count(id)) viewed.insert(place);
    for (const Uuid& id : fleet.live(0)) covered.insert(place_of.at(id));
    EXPECT_EQ(covered, viewed);
    if (::testing::Test::HasFailure()) break;
  }
  // Not vacuous: the schedules made the matcher supersede nodes, and (with deletions and
  // path memory) bring some back.
  EXPECT_GT(superseded_total, size_t(schedules));
  EXPECT_GT(revived_total, 0u);
  std::printf("%d schedules: %zu supersessions, %zu revivals in the final trades\n", schedules, superseded_total,
              revived_total);
}

int match_schedules() {
  const char* env = std::getenv("XMAP_PROPERTY_SCHEDULES");
  return env ? std::max(1, std::atoi(env) / 2) : 500;
}

TEST(Merge, MatchConvergesUnderRandomSchedules) { run_match_schedules(Choice::inliers, match_schedules(), 5000); }

TEST(Merge, MatchConvergesWithPathMemory) { run_match_schedules(Choice::memory, match_schedules(), 7000); }

// Path memory grows after insertion, so two robots can rank a pair in opposite directions:
// each keeps its own view live. Once they trade, the per-agent counters join and both agree
// on one survivor, the one visited more in total.
TEST(Merge, PathMemoryResolvesOppositeDecisionsToOneSurvivor) {
  testing::TempDir d;
  Fleet fleet(d.path() + "/r", 2, Choice::memory);
  std::mt19937_64 rng(13);
  testing::Place place = testing::make_place(rng, 500);
  Node a = testing::make_view(rng, place, {}, "robot0");
  Node b = testing::make_view(rng, place, {}, "robot1");
  PatchInput pa, pb;
  pa.inserts = {{a, 1}};
  pb.inserts = {{b, 1}};
  ASSERT_TRUE(record_patch(fleet.on(0), pa, "in", opts(0)).ok());
  ASSERT_TRUE(record_patch(fleet.on(1), pb, "in", opts(1)).ok());
  ASSERT_TRUE(fleet.trade(0, 1, MergePolicy::match).ok());
  ASSERT_TRUE(fleet.trade(1, 0, MergePolicy::match).ok());
  ASSERT_EQ(fleet.state(0), fleet.state(1));
  ASSERT_EQ(fleet.live(0).size(), 1u);
  // Each robot now localises against its own view: robot0 visits a 3 times, robot1 visits b
  // 5 times. Each, alone, decides the pair its own way.
  PatchInput va, vb;
  va.visits = {{a.id, 3, 1}};
  vb.visits = {{b.id, 5, 1}};
  ASSERT_TRUE(record_patch(fleet.on(0), va, "in", opts(0)).ok());
  ASSERT_TRUE(record_patch(fleet.on(1), vb, "in", opts(1)).ok());
  EXPECT_EQ(fleet.live(0), std::set<Uuid>{a.id});
  EXPECT_EQ(fleet.live(1), std::set<Uuid>{b.id});
  // They trade: one survivor, b (5 visits against 3), on both, whichever way round.
  ASSERT_TRUE(fleet.trade(0, 1, MergePolicy::match).ok());
  ASSERT_TRUE(fleet.trade(1, 0, MergePolicy::match).ok());
  EXPECT_EQ(fleet.state(0), fleet.state(1));
  EXPECT_EQ(fleet.live(0), std::set<Uuid>{b.id});
  expect_clean(fleet.on(0), fleet.state(0));
  // More visits to a by robot1 tip the balance back, and the merge follows.
  PatchInput va2;
  va2.visits = {{a.id, 4, 1}};
  ASSERT_TRUE(record_patch(fleet.on(1), va2, "in", opts(1)).ok());
  EXPECT_EQ(fleet.live(1), std::set<Uuid>{a.id});  // 3 + 4 = 7 > 5
  ASSERT_TRUE(fleet.trade(0, 1, MergePolicy::match).ok());
  EXPECT_EQ(fleet.state(0), fleet.state(1));
  expect_clean(fleet.on(1), fleet.state(1));
}

// The paper's randomised verification under Γ_M: toy views of shared places match, so the
// fleet keeps fewer nodes than Γ∪'s k·Σμ, and every trial still converges.
TEST(Simulate, MatchPolicyConvergesAndDeduplicates) {
  testing::TempDir d;
  ConvergenceOptions o;
  o.robots = 3;
  o.forays = 3;
  o.trials = 4;
  o.mu = {12};
  o.sigma = {2};
  o.seed = 3;
  o.policy = MergePolicy::match;
  o.scratch = d.path();
  auto r = simulate_convergence(o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->converged, r->trials) << r->first_failure;
  ASSERT_EQ(r->basins.size(), 3u);
  EXPECT_LT(r->basins.back().mean, r->basins.back().predicted_mean);
  EXPECT_GT(r->basins.back().mean, 0.0);
}

}  // namespace
}  // namespace xmap
