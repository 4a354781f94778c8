#include "xmap/storage/live.h"

#include <gtest/gtest.h>

#include "test_util.h"
#include "xmap/model/codec.h"
#include "xmap/storage/patch.h"

namespace xmap {
namespace {

Uuid id_of(int n) {
  Uuid u;
  u.bytes[15] = uint8_t(n);
  u.bytes[6] = 0x40;
  u.bytes[8] = 0x80;
  return u;
}

Pose random_pose(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-2, 2);
  Pose p;
  p.translation = Eigen::Vector3d(u(rng), u(rng), u(rng));
  p.rotation = Eigen::Quaterniond(Eigen::Vector4d(u(rng), u(rng), u(rng), u(rng)).normalized());
  EXPECT_TRUE(canonicalize_pose(p).ok());
  return p;
}

// The pose of y in x's frame (p_x = pose · p_y) for world poses w (p_world = w · p_local).
Pose relative(const Pose& wx, const Pose& wy) {
  Pose p = compose(inverse(wx), wy);
  EXPECT_TRUE(canonicalize_pose(p).ok());
  return p;
}

void expect_near(const Pose& a, const Pose& b) {
  EXPECT_LT((a.translation - b.translation).norm(), 1e-9);
  EXPECT_LT(a.rotation.angularDistance(b.rotation), 1e-9);
}

// A chain a -> b -> c of supersessions: a's out-edge and an edge into a both reach the survivor
// c, poses composed through the chain, and agree with the robots' world poses.
TEST(LiveMap, ReattachesEdgesThroughASupersessionChain) {
  testing::TempDir d;
  auto repo = std::move(Repository::init(d.path() + "/r", InitOptions{Format{1, 2, Choice::inliers, {}, {}}, {}, ""}).value());
  repo.set_durable(false);
  std::mt19937_64 rng(3);
  const Uuid a = id_of(1), b = id_of(2), c = id_of(3), x = id_of(4), dn = id_of(5);
  Pose wa = random_pose(rng), wb = random_pose(rng), wc = random_pose(rng), wx = random_pose(rng),
       wd = random_pose(rng);
  PatchInput p;
  auto node = [&](const Uuid& id, double inliers, std::vector<Edge> edges) {
    Node n;
    n.id = id;
    n.agent = "robot";
    n.quality["vo_inliers"] = inliers;
    n.edges = std::move(edges);
    ASSERT_TRUE(canonicalize(n).ok());
    p.inserts.push_back({n, p.inserts.size() + 1});
  };
  node(a, 1, {Edge{x, EdgeKind::odometry, relative(wa, wx), std::nullopt}});
  node(b, 2, {});
  node(c, 3, {});
  node(x, 0, {});
  node(dn, 0, {Edge{a, EdgeKind::localisation, relative(wd, wa), std::nullopt}});
  // a~b and b~c, not a~c: a is superseded by b, and b by c.
  p.matches.push_back({a, b, 0.5f, 20, relative(wa, wb), 10});
  p.matches.push_back({b, c, 0.5f, 20, relative(wb, wc), 11});
  PatchOptions o;
  o.agent = "robot";
  auto r = record_patch(repo, p, "test", o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  Oid state = r->commit.tree;

  auto live_c = live_edges(repo, state, c);
  ASSERT_TRUE(live_c.ok()) << live_c.status().message();
  ASSERT_EQ(live_c->size(), 1u);
  EXPECT_EQ((*live_c)[0].to, x);
  EXPECT_EQ((*live_c)[0].from, a);
  EXPECT_EQ((*live_c)[0].target, x);
  expect_near((*live_c)[0].pose, relative(wc, wx));

  auto live_d = live_edges(repo, state, dn);
  ASSERT_TRUE(live_d.ok());
  ASSERT_EQ(live_d->size(), 1u);
  EXPECT_EQ((*live_d)[0].to, c);
  EXPECT_EQ((*live_d)[0].target, a);
  EXPECT_EQ((*live_d)[0].kind, EdgeKind::localisation);
  expect_near((*live_d)[0].pose, relative(wd, wc));

  // Superseded and unknown nodes have no live edges; deleting the target drops the edge.
  EXPECT_EQ(live_edges(repo, state, a).status().code(), Code::not_found);
  PatchInput del;
  del.deletes.push_back({x, 1});
  auto r2 = record_patch(repo, del, "test", o);
  ASSERT_TRUE(r2.ok()) << r2.status().message();
  auto after = live_edges(repo, r2->commit.tree, c);
  ASSERT_TRUE(after.ok());
  EXPECT_TRUE(after->empty());
}

}  // namespace
}  // namespace xmap
