// The marketplace catalogue (Section VI): product policies, wares, advisories,
// advertisements and shopping lists.
#include "xmap/market/catalogue.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace xmap {
namespace {

using Strings = std::vector<std::string>;

Uuid id_of(uint64_t n) {
  Uuid u;
  for (int i = 0; i < 8; ++i) u.bytes[15 - i] = static_cast<uint8_t>(n >> (8 * i));
  return u;
}

Node labelled(uint64_t id, std::optional<std::string> product) {
  Node n;
  n.id = id_of(id);
  n.agent = "robot1";
  n.product = std::move(product);
  return n;
}

TEST(Catalogue, LabelPolicyUsesNodeLabelsAndStreetBlocks) {
  auto p = make_label_policy();
  EXPECT_EQ(p->name(), "label");
  EXPECT_EQ(p->product(labelled(1, "BROAD/03")), "BROAD/03");
  EXPECT_EQ(p->product(labelled(1, std::nullopt)), std::nullopt);
  EXPECT_EQ(p->adjacent("BROAD/03"), (Strings{"BROAD/02", "BROAD/04"}));
  EXPECT_EQ(p->adjacent("BROAD/00"), (Strings{"BROAD/01"}));
  EXPECT_EQ(p->adjacent("BROAD/99"), (Strings{"BROAD/98"}));
  EXPECT_EQ(p->adjacent("HIGH ST/10"), (Strings{"HIGH ST/09", "HIGH ST/11"}));
  EXPECT_TRUE(p->adjacent("BROAD").empty());
  EXPECT_TRUE(p->adjacent("/03").empty());
  EXPECT_TRUE(p->adjacent("BROAD/3").empty());
  EXPECT_TRUE(p->adjacent("BROAD/0x").empty());
  EXPECT_TRUE(p->adjacent("BROAD/103").empty()) << "three digits are not a block number";
}

TEST(Catalogue, LabelPolicyTopologyOverridesArithmetic) {
  auto p = make_label_policy({{"BROAD/01", {"TURL/00", "CORN/05", "TURL/00", "BROAD/01"}}, {"PARK", {}}});
  EXPECT_EQ(p->adjacent("BROAD/01"), (Strings{"CORN/05", "TURL/00"}));
  EXPECT_TRUE(p->adjacent("PARK").empty());
  EXPECT_EQ(p->adjacent("BROAD/02"), (Strings{"BROAD/01", "BROAD/03"})) << "not in the topology";
}

TEST(Catalogue, GpsPolicyCells) {
  auto p = make_gps_policy(10);
  EXPECT_EQ(p->name(), "gps");
  Node n = labelled(1, "BROAD/01");
  EXPECT_EQ(p->product(n), std::nullopt);
  n.quality["gps_x"] = 25;
  EXPECT_EQ(p->product(n), std::nullopt);
  n.quality["gps_y"] = -0.5;
  EXPECT_EQ(p->product(n), "gps/2/-1");
  n.quality["gps_x"] = -10;
  n.quality["gps_y"] = 0;
  EXPECT_EQ(p->product(n), "gps/-1/0");
  n.quality["gps_x"] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(p->product(n), std::nullopt);
  n.quality["gps_x"] = 1e300;
  EXPECT_EQ(p->product(n), std::nullopt);
  EXPECT_EQ(p->adjacent("gps/0/-1"),
            (Strings{"gps/-1/-1", "gps/-1/-2", "gps/-1/0", "gps/0/-2", "gps/0/0", "gps/1/-1", "gps/1/-2", "gps/1/0"}));
  EXPECT_TRUE(p->adjacent("gps/01/2").empty());
  EXPECT_TRUE(p->adjacent("gps/1").empty());
  EXPECT_TRUE(p->adjacent("BROAD/01").empty());
  n.quality["gps_x"] = 5;
  EXPECT_EQ(make_gps_policy(0)->product(n), std::nullopt);
  EXPECT_EQ(make_gps_policy(std::nan(""))->product(n), std::nullopt);
}

TEST(Catalogue, ItemiseSortsWares) {
  std::vector<Node> nodes{labelled(5, "B"), labelled(2, "A"), labelled(9, std::nullopt), labelled(1, "B"),
                          labelled(5, "B")};
  auto wares = itemise(nodes, *make_label_policy());
  ASSERT_EQ(wares.size(), 3u);
  EXPECT_EQ(wares["A"], (std::vector<Uuid>{id_of(2)}));
  EXPECT_EQ(wares["B"], (std::vector<Uuid>{id_of(1), id_of(5)}));
  EXPECT_EQ(wares[""], (std::vector<Uuid>{id_of(9)}));
}

Ledger market() {
  Ledger l;
  l.record_purchase({1, "r2", "A", 3, {}});
  l.record_purchase({2, "r3", "A", 5, {}});
  l.record_purchase({3, "r4", "A", 5, {}});
  l.record_purchase({4, "r2", "B", 1, {}});
  l.record_purchase({5, "r2", "", 100, {}});  // whole map: no product belief
  return l;
}

TEST(Catalogue, AdvisoriesNameTheFavouriteSellerPerProduct) {
  auto a = advisories(market());
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a[0], (Advisory{"A", "r3", 5, 1})) << "r3 and r4 tie on 5: the smaller name";
  EXPECT_EQ(a[1], (Advisory{"B", "r2", 1, 1}));
  EXPECT_TRUE(advisories(Ledger()).empty());
}

TEST(Catalogue, AdvertisementsAreBestSellersFirst) {
  Ledger l;
  l.record_purchase({1, "r2", "C", 1, {id_of(100)}});
  l.record_sale("r2", "A", std::vector<Uuid>{id_of(1), id_of(2)});
  l.record_sale("r3", "B", std::vector<Uuid>{id_of(3)});
  l.record_sale("r4", "C", std::vector<Uuid>{id_of(4), id_of(100)});
  l.record_sale("r4", "A", std::vector<Uuid>{id_of(2)});
  l.record_sale("r4", "", std::vector<Uuid>{id_of(5), id_of(6), id_of(7)});
  auto ads = advertisements(l, 10);
  EXPECT_EQ(ads, (std::vector<Advertisement>{{"A", 2}, {"B", 1}, {"C", 1}}));
  EXPECT_EQ(advertisements(l, 1), (std::vector<Advertisement>{{"A", 2}}));
  EXPECT_TRUE(advertisements(l, 0).empty());
}

TEST(Catalogue, ShoppingNames) {
  for (Shopping s : {Shopping::current, Shopping::window, Shopping::recommend})
    EXPECT_EQ(parse_shopping(shopping_name(s)), s);
  EXPECT_EQ(parse_shopping("WINDOW"), Shopping::window);
  EXPECT_FALSE(parse_shopping("windows"));
}

TEST(Catalogue, ShoppingCurrentAndWindow) {
  auto p = make_label_policy({{"X", {"Y", "BROAD/05"}}});
  const std::map<std::string, std::vector<Advertisement>> no_ads;
  Ledger l;
  auto cur = shopping_list(Shopping::current, "BROAD/03", *p, 2, {}, no_ads, l);
  EXPECT_EQ(cur, (std::vector<Want>{{"BROAD/03", std::nullopt}}));
  auto win = shopping_list(Shopping::window, "BROAD/03", *p, 2, {}, no_ads, l);
  std::vector<Want> want;
  for (const char* s : {"BROAD/03", "BROAD/02", "BROAD/04", "BROAD/01", "BROAD/05"}) want.push_back({s, std::nullopt});
  EXPECT_EQ(win, want);
  EXPECT_EQ(shopping_list(Shopping::window, "BROAD/03", *p, 0, {}, no_ads, l), cur);
  // Through the topology: X -> {BROAD/05, Y}, then BROAD/04 and BROAD/06 (Y has none).
  auto wx = shopping_list(Shopping::window, "X", *p, 2, {}, no_ads, l);
  want.clear();
  for (const char* s : {"X", "BROAD/05", "Y", "BROAD/04", "BROAD/06"}) want.push_back({s, std::nullopt});
  EXPECT_EQ(wx, want);
}

TEST(Catalogue, ShoppingRecommendBuysTheFavouritesBestSeller) {
  auto p = make_label_policy();
  Ledger own = market();  // own favourite for A: r3 (mean 5)
  std::map<std::string, std::vector<Advertisement>> ads{
      {"r3", {{"Q", 4}, {"P", 9}, {"R", 9}}},
      {"r4", {{"S", 50}}},
  };
  // Peers vote r4 twice and r3 once: with our own vote, r3 and r4 have 2 each; r4's best
  // mean (7) beats r3's (5).
  std::vector<Advisory> peers{{"A", "r4", 7, 3}, {"A", "r4", 6, 10}, {"A", "r3", 4, 2}, {"B", "r9", 99, 99}};
  auto list = shopping_list(Shopping::recommend, "A", *p, 1, peers, ads, own);
  EXPECT_EQ(list, (std::vector<Want>{{"A", std::nullopt}, {"S", "r4"}}));

  // Without peers our own advisory decides: r3, whose best sellers P and R tie: P.
  list = shopping_list(Shopping::recommend, "A", *p, 1, {}, ads, own);
  EXPECT_EQ(list, (std::vector<Want>{{"A", std::nullopt}, {"P", "r3"}}));

  // Equal votes and means: the smaller name.
  std::vector<Advisory> tie{{"A", "r4", 5, 1}};
  list = shopping_list(Shopping::recommend, "A", *p, 1, tie, ads, own);
  EXPECT_EQ(list, (std::vector<Want>{{"A", std::nullopt}, {"P", "r3"}}));

  // A favourite without advertisements, or nobody's opinion, adds nothing.
  list = shopping_list(Shopping::recommend, "B", *p, 1, {}, ads, own);  // favourite r2: no ads
  EXPECT_EQ(list, (std::vector<Want>{{"B", std::nullopt}}));
  list = shopping_list(Shopping::recommend, "Z", *p, 1, peers, ads, own);
  EXPECT_EQ(list, (std::vector<Want>{{"Z", std::nullopt}}));
}

}  // namespace
}  // namespace xmap
