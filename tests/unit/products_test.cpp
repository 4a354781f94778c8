#include "xmap/merge/products.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "places.h"
#include "test_util.h"
#include "xmap/merge/fsck.h"
#include "xmap/merge/merge.h"
#include "xmap/model/codec.h"
#include "xmap/storage/patch.h"

namespace xmap {
namespace {

TEST(Products, RefComponentsRoundTrip) {
  for (std::string p : {"BROAD/03", "", "a b", "x.lock", "%", "ST-ANNES_1", "caf\xc3\xa9"}) {
    std::string c = product_ref_component(p);
    EXPECT_EQ(product_from_ref_component(c), p) << c;
    EXPECT_EQ(c.find_first_of("/. ~^:?*[\\"), std::string::npos) << c;
  }
  EXPECT_EQ(product_ref_component("BROAD/03"), "BROAD%2F03");
  EXPECT_FALSE(product_from_ref_component("%2"));
  EXPECT_FALSE(product_from_ref_component("%41"));  // 'A' is written plain
  EXPECT_FALSE(product_from_ref_component("a/b"));
}

// Robots as branches of one scratch repository, each serving its products under its own prefix.
class Market {
 public:
  Market(const std::string& path, size_t robots, Choice choice)
      : repo_(std::move(Repository::init(path, InitOptions{Format{1, 2, choice, {}, {}}, {}, ""}).value())) {
    repo_.set_durable(false);
    Oid root = *repo_.head();
    for (size_t r = 0; r < robots; ++r) EXPECT_TRUE(repo_.update_ref_for_test(branch(r), root).ok());
  }
  ~Market() { repo_.set_durable(true); }
  static std::string branch(size_t r) { return "refs/heads/robot" + std::to_string(r); }
  static std::string prefix(size_t r) { return "refs/xmap/products/robot" + std::to_string(r) + "/"; }
  Repository& on(size_t r) {
    repo_.use_branch(branch(r));
    return repo_;
  }
  Oid state(size_t r) { return on(r).read_commit(*on(r).head())->tree; }

  Result<std::vector<PublishedProduct>> publish(size_t r) {
    PublishOptions o;
    o.prefix = prefix(r);
    o.author.name = "robot" + std::to_string(r);
    o.author.email = "robot@xmap";
    return publish_products(on(r), *on(r).head(), [](const Node& n) { return n.product; }, o);
  }
  // Robot `buyer` buys `product` from `seller`: merges the seller's product commit. Returns
  // whether the buyer's state changed.
  Result<bool> buy(size_t buyer, size_t seller, const std::string& product) {
    XMAP_ASSIGN(auto refs, publish(seller));
    for (const PublishedProduct& p : refs) {
      if (p.product != product) continue;
      Oid before = state(buyer);
      MergeOptions o;
      o.policy = MergePolicy::match;
      o.commit.agent = "robot" + std::to_string(buyer);
      XMAP_ASSIGN(MergeResult m, merge_into_head(on(buyer), p.commit, o));
      (void)m;
      return state(buyer) != before;
    }
    return false;  // the seller has no such product
  }

 private:
  Repository repo_;
};

// Section VI's partial purchases still converge: robots record views of places (matches across
// robots, so Γ_M supersedes), chain them with odometry edges (so products have frontiers), delete
// now and then, and buy random products from random sellers in random orders. After every
// purchase the buyer's map passes fsck; once every robot has bought every product from every
// seller until nothing changes, all hold one state, and it is the state whole-map trades give.
TEST(Products, PartialPurchasesConverge) {
  testing::TempDir d;
  const std::vector<std::string> products = {"ST/00", "ST/01", "ST/02", ""};
  size_t frontier_seen = 0, purchases = 0, superseded = 0;
  const int schedules = 12;
  for (int s = 0; s < schedules; ++s) {
    uint64_t seed = 9100 + uint64_t(s);
    SCOPED_TRACE("seed " + std::to_string(seed));
    std::mt19937_64 rng(seed);
    const size_t robots = 3;
    Market market(d.path() + "/m" + std::to_string(s), robots, Choice::inliers);
    std::vector<testing::Place> places;
    for (int i = 0; i < 4; ++i) places.push_back(testing::make_place(rng, 900));
    std::vector<std::optional<Uuid>> last(robots);
    for (int step = 0; step < 24; ++step) {
      size_t r = rng() % robots;
      if (rng() % 3 == 0) {
        size_t seller = rng() % robots;
        if (seller == r) continue;
        auto bought = market.buy(r, seller, products[rng() % products.size()]);
        ASSERT_TRUE(bought.ok()) << bought.status().message();
        ++purchases;
        auto f = fsck_state(market.on(r), market.state(r));
        ASSERT_TRUE(f.ok());
        EXPECT_TRUE(f->ok()) << (f->problems.empty() ? "" : f->problems[0].id + " " + f->problems[0].message);
        frontier_seen += f->frontier_edges;
        continue;
      }
      PatchInput p;
      size_t line = 0;
      Oid st = market.state(r);
      auto live = [&](const Uuid& id) {
        auto e = market.on(r).entry(st, EntryKind::node, id);
        return e.ok() && e->has_value();
      };
      if (last[r] && live(*last[r]) && rng() % 6 == 0) {
        p.deletes.push_back({*last[r], ++line});
        last[r].reset();
      } else {
        size_t place = rng() % places.size();
        testing::ViewOptions o;
        o.features = 300;
        o.offset = rng() % 600;
        o.inliers = double(rng() % 4);
        Node n = testing::make_view(rng, places[place], o, "robot" + std::to_string(r));
        // Places straddle products; "" is no label (sold under "").
        const std::string& label = products[(place + rng() % 2) % products.size()];
        n.product = label.empty() ? std::nullopt : std::optional<std::string>(label);
        if (last[r] && live(*last[r])) {
          Edge e;
          e.to = *last[r];
          e.pose.translation = Eigen::Vector3d(2, 0, 0);
          n.edges.push_back(e);
        }
        ASSERT_TRUE(canonicalize(n).ok());
        last[r] = n.id;
        p.inserts.push_back({n, ++line});
      }
      PatchOptions po;
      po.agent = "robot" + std::to_string(r);
      auto rec = record_patch(market.on(r), p, "in", po);
      ASSERT_TRUE(rec.ok()) << rec.status().message();
    }
    // Buy everything from everyone, in random order, until a whole round changes nothing.
    for (int round = 0;; ++round) {
      ASSERT_LT(round, 10) << "purchases never settle";
      std::vector<std::tuple<size_t, size_t, size_t>> all;
      for (size_t a = 0; a < robots; ++a)
        for (size_t b = 0; b < robots; ++b)
          for (size_t p = 0; p < products.size(); ++p)
            if (a != b) all.emplace_back(a, b, p);
      std::shuffle(all.begin(), all.end(), rng);
      bool changed = false;
      for (auto [a, b, p] : all) {
        auto bought = market.buy(a, b, products[p]);
        ASSERT_TRUE(bought.ok()) << bought.status().message();
        changed |= *bought;
      }
      if (!changed) break;
    }
    Oid one = market.state(0);
    for (size_t r = 1; r < robots; ++r) EXPECT_EQ(market.state(r), one) << "robot " << r;
    auto f = fsck_state(market.on(0), one);
    ASSERT_TRUE(f.ok());
    EXPECT_TRUE(f->ok());
    EXPECT_EQ(f->frontier_edges, 0u);  // everything bought: no frontier left
    // The same as whole-map trades: robot 0's full merge of the others changes nothing.
    for (size_t r = 1; r < robots; ++r) {
      MergeOptions o;
      o.policy = MergePolicy::match;
      o.commit.agent = "robot0";
      ASSERT_TRUE(merge_into_head(market.on(0), *market.on(r).head(), o).ok());
      EXPECT_EQ(market.state(0), one);
    }
    size_t tombs = 0;
    ASSERT_TRUE(market.on(0).for_each(one, EntryKind::superseded, [&](const Uuid&, const Oid&) {
      ++tombs;
      return Status::Ok();
    }).ok());
    superseded += tombs;
    if (::testing::Test::HasFailure()) break;
  }
  // Not vacuous: purchases left frontiers along the way, and Γ_M superseded nodes.
  EXPECT_GT(purchases, size_t(schedules));
  EXPECT_GT(frontier_seen, 0u);
  EXPECT_GT(superseded, 0u);
  std::printf("%d schedules: %zu random purchases, %zu frontier edges seen, %zu superseded at the end\n", schedules,
              purchases, frontier_seen, superseded);
}

// A product holds just its nodes and what closes them, and republishing an unchanged map moves
// no ref.
TEST(Products, ProductHoldsItsNodesAndRepublishingIsANoOp) {
  testing::TempDir d;
  Market market(d.path() + "/m", 1, Choice::inliers);
  std::mt19937_64 rng(5);
  PatchInput p;
  size_t line = 0;
  std::optional<Uuid> prev;
  std::map<std::string, std::set<Uuid>> by_product;
  for (int i = 0; i < 9; ++i) {
    Node n = testing::make_node(rng, 8, 0);
    n.product = i < 3 ? "A/00" : i < 6 ? "A/01" : "B/00";
    if (prev) {
      Edge e;
      e.to = *prev;
      n.edges.push_back(e);
    }
    ASSERT_TRUE(canonicalize(n).ok());
    prev = n.id;
    by_product[*n.product].insert(n.id);
    p.inserts.push_back({n, ++line});
  }
  PatchOptions po;
  po.agent = "robot0";
  ASSERT_TRUE(record_patch(market.on(0), p, "in", po).ok());
  auto first = market.publish(0);
  ASSERT_TRUE(first.ok()) << first.status().message();
  ASSERT_EQ(first->size(), 3u);
  for (const PublishedProduct& pp : *first) {
    EXPECT_TRUE(pp.changed);
    EXPECT_EQ(pp.nodes, 3u) << pp.product;
    std::set<Uuid> live;
    ASSERT_TRUE(market.on(0).for_each(pp.tree, EntryKind::node, [&](const Uuid& id, const Oid&) {
      live.insert(id);
      return Status::Ok();
    }).ok());
    EXPECT_EQ(live, by_product[pp.product]);
    auto f = fsck_state(market.on(0), pp.tree);
    ASSERT_TRUE(f.ok());
    EXPECT_TRUE(f->ok());
    EXPECT_EQ(f->frontier_edges, pp.product == "A/00" ? 0u : 1u) << pp.product;
  }
  auto again = market.publish(0);
  ASSERT_TRUE(again.ok());
  for (size_t i = 0; i < again->size(); ++i) {
    EXPECT_FALSE((*again)[i].changed);
    EXPECT_EQ((*again)[i].commit, (*first)[i].commit);
  }
  auto listed = list_products(market.on(0), Market::prefix(0));
  ASSERT_TRUE(listed.ok());
  ASSERT_EQ(listed->size(), 3u);
  EXPECT_EQ((*listed)[1].product, "A/01");
  EXPECT_EQ((*listed)[1].ref, Market::prefix(0) + "A%2F01");
}

}  // namespace
}  // namespace xmap
