#include "xmap/merge/merge.h"

#include <gtest/gtest.h>

#include <set>

#include "test_util.h"
#include "xmap/merge/fsck.h"
#include "xmap/model/codec.h"

namespace xmap {
namespace {

// A fleet simulated as branches of one scratch repository: robots share the object store, so a
// trade needs no transport, and only the merge itself is under test.
class Fleet {
 public:
  Fleet(const std::string& path, size_t robots) : repo_(std::move(Repository::init(path, {}).value())) {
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
  Status trade(size_t into, size_t from) {
    Oid theirs = *on(from).head();
    MergeOptions o;
    o.commit.agent = "robot" + std::to_string(into);
    return merge_into_head(on(into), theirs, o).status();
  }

 private:
  Repository repo_;
};

PatchOptions opts(size_t robot) {
  PatchOptions o;
  o.agent = "robot" + std::to_string(robot);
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
  auto again = merge_into_head(fleet.on(2), *fleet.on(1).head(), MergeOptions{});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->kind, MergeResult::Kind::up_to_date);
  EXPECT_EQ(*fleet.on(2).head(), head2);
  ASSERT_TRUE(fleet.trade(3, 0).ok());
  EXPECT_EQ(*fleet.on(3).head(), head3);
}

// Randomised commutation verification (Section IV-G) on the real merge: robots record and
// delete at random and trade in random pairs, with some trades dropped; once everyone has
// traded with everyone, all states are one, and it is exactly the union of what was recorded
// minus what was deleted. Seeds are printed on failure.
TEST(Merge, ConvergesUnderRandomSchedules) {
  const char* env = std::getenv("XMAP_PROPERTY_SCHEDULES");
  const int schedules = env ? std::atoi(env) : 300;
  testing::TempDir d;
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
    if (::testing::Test::HasFailure()) break;
  }
}

}  // namespace
}  // namespace xmap
