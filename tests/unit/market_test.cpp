// The random source, tender adjudication and the bandit strategies (Sections V-C, V-D).
#include "xmap/market/tender.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "xmap/market/value.h"
#include "xmap/rng.h"

namespace xmap {
namespace {

// ---- Rng ----

TEST(Rng, MatchesPublishedReferenceValues) {
  // splitmix64's first output from state 0 (Vigna's splitmix64.c) and FNV-1a's test vectors.
  uint64_t state = 0;
  EXPECT_EQ(splitmix64(state), 0xe220a8397b1dcdafULL);
  EXPECT_EQ(seed_from(""), 0xcbf29ce484222325ULL);
  EXPECT_EQ(seed_from("a"), 0xaf63dc4c8601ec8cULL);
  EXPECT_EQ(seed_from("foobar"), 0x85944171f73967e8ULL);
}

TEST(Rng, XoshiroOutputIsPinned) {
  // Cross-checked against an independent Python transcription of xoshiro256** and splitmix64:
  // any change here changes every fleet run's bytes.
  Rng r(42);
  EXPECT_EQ(r.next(), 0x15780b2e0c2ec716ULL);
  EXPECT_EQ(r.next(), 0x6104d9866d113a7eULL);
  EXPECT_EQ(r.next(), 0xae17533239e499a1ULL);
  EXPECT_EQ(r.next(), 0xecb8ad4703b360a1ULL);
  Rng z(0);
  EXPECT_EQ(z.next(), 0x99ec5f36cb75f2b4ULL);
  EXPECT_EQ(z.next(), 0xbf6e1f784956452aULL);
}

TEST(Rng, UniformIsTheTop53BitsOfOneDraw) {
  Rng a(7), b(7);
  for (int i = 0; i < 1000; ++i) {
    double u = a.uniform();
    uint64_t x = b.next();
    EXPECT_EQ(u, static_cast<double>(x >> 11) / 9007199254740992.0);
    EXPECT_GE(u, 0.0);
    EXPECT_LT(u, 1.0);
  }
}

TEST(Rng, BelowIsInRangeAndUnbiased) {
  Rng r(99);
  EXPECT_EQ(r.below(0), 0u);
  EXPECT_EQ(r, Rng(99)) << "below(0) draws nothing";
  for (int i = 0; i < 1000; ++i) EXPECT_EQ(r.below(1), 0u);
  // Chi-square over 6 bins, 60000 draws: 5 degrees of freedom, 20.5 is the 0.999 quantile.
  std::vector<int> bins(6);
  for (int i = 0; i < 60000; ++i) ++bins[r.below(6)];
  double chi2 = 0;
  for (int c : bins) chi2 += (c - 10000.0) * (c - 10000.0) / 10000.0;
  EXPECT_LT(chi2, 20.5);
  // A bound just over 2^63 rejects nearly half the draws; results must stay below it.
  const size_t big = (size_t{1} << 63) + 12345;
  for (int i = 0; i < 200; ++i) EXPECT_LT(r.below(big), big);
}

TEST(Rng, ForkDependsOnSeedAndStreamOnly) {
  Rng a(5);
  Rng child = a.fork(3);
  (void)a.next();
  (void)a.next();
  EXPECT_EQ(a.fork(3), child) << "drawing from the parent must not change its forks";
  EXPECT_EQ(Rng(5).fork(3), child);
  EXPECT_NE(Rng(5).fork(4).next(), Rng(5).fork(3).next());
  EXPECT_NE(Rng(6).fork(3).next(), Rng(5).fork(3).next());
  EXPECT_NE(Rng(5).fork(0).next(), Rng(5).next());
}

// ---- value ----

TEST(Value, NodeValueReadsTheChoicePolicysFigure) {
  Node n;
  EXPECT_EQ(node_value(n, Choice::inliers, 9), 0.0);
  n.quality["vo_inliers"] = 140;
  n.quality["appearance"] = 0.75;
  EXPECT_EQ(node_value(n, Choice::inliers, 9), 140.0);
  EXPECT_EQ(node_value(n, Choice::appearance, 9), 0.75);
  EXPECT_EQ(node_value(n, Choice::memory, 9), 9.0);
  n.quality["vo_inliers"] = -3;
  n.quality["appearance"] = std::nan("");
  EXPECT_EQ(node_value(n, Choice::inliers, 0), 0.0);
  EXPECT_EQ(node_value(n, Choice::appearance, 0), 0.0);
}

TEST(Value, PriceIsTheMeanPerNode) {
  EXPECT_EQ(price_of({}), (Price{0, 0}));
  std::vector<double> v{1, 2, 3, 6};
  EXPECT_EQ(price_of(v), (Price{3, 4}));
  std::vector<double> bad{4, std::nan(""), -2, 2};
  EXPECT_EQ(price_of(bad), (Price{1.5, 4}));
}

// ---- tender ----

Ledger ledger_with(std::initializer_list<std::pair<const char*, double>> means) {
  Ledger l;
  for (const auto& [seller, mean] : means) l.beliefs[seller].observe(mean);
  return l;
}

TEST(Tender, PicksTheSellerLeastPerturbedFromBelief) {
  Ledger l = ledger_with({{"a", 1.0}, {"b", 2.0}, {"c", 3.0}});
  // |m' - E[m]|: a 0.5, b 0.125, c 1.0; x has no belief whatever its offer.
  std::vector<Offer> offers{{"a", 1.5}, {"x", 2.0}, {"c", 2.0}, {"b", 2.125}};
  auto w = adjudicate(offers, l, ExploitRule::tender);
  ASSERT_TRUE(w);
  EXPECT_EQ(offers[*w].seller, "b");
  // The best lever ignores the offers' values: c has the best mean.
  w = adjudicate(offers, l, ExploitRule::best_mean);
  ASSERT_TRUE(w);
  EXPECT_EQ(offers[*w].seller, "c");
}

TEST(Tender, BreaksTiesByLargerMeanThenSmallerName) {
  Ledger l = ledger_with({{"a", 1.0}, {"b", 2.0}, {"c", 2.0}, {"d", 2.0}});
  std::vector<Offer> offers{{"a", 1.25}, {"b", 1.75}};  // both 0.25 away: b has the larger mean
  EXPECT_EQ(*adjudicate(offers, l, ExploitRule::tender), 1u);
  offers = {{"d", 2.25}, {"c", 1.75}, {"b", 2.5}};  // c and d tie on distance and mean: c
  EXPECT_EQ(*adjudicate(offers, l, ExploitRule::tender), 1u);
  offers = {{"d", 0}, {"c", 9}, {"a", 5}};  // best mean: c and d tie on 2.0, c is smaller
  EXPECT_EQ(*adjudicate(offers, l, ExploitRule::best_mean), 1u);
}

TEST(Tender, NoLeverWithoutABelief) {
  Ledger l = ledger_with({{"a", 1.0}});
  l.beliefs["z"];  // an entry with no observation is no belief
  std::vector<Offer> offers{{"b", 1.0}, {"z", 1.0}, {"a", std::nan("")}};
  EXPECT_FALSE(adjudicate(offers, l, ExploitRule::tender));
  EXPECT_FALSE(adjudicate(offers, l, ExploitRule::best_mean));
  EXPECT_FALSE(adjudicate({}, l, ExploitRule::tender));
}

TEST(Strategy, NamesRoundTripAndParseUpperCase) {
  for (Strategy s : {Strategy::all, Strategy::explore, Strategy::exploit, Strategy::explore_exploit,
                     Strategy::central})
    EXPECT_EQ(parse_strategy(strategy_name(s)), s);
  EXPECT_STREQ(strategy_name(Strategy::explore_exploit), "bandit-explore-exploit");
  EXPECT_EQ(parse_strategy("BANDIT-EXPLORE"), Strategy::explore);
  EXPECT_EQ(parse_strategy("Central"), Strategy::central);
  EXPECT_FALSE(parse_strategy("explore"));
  EXPECT_FALSE(parse_strategy(""));
  EXPECT_EQ(parse_exploit_rule("BEST-MEAN"), ExploitRule::best_mean);
  EXPECT_EQ(parse_exploit_rule("tender"), ExploitRule::tender);
  EXPECT_FALSE(parse_exploit_rule("best_mean"));
}

TEST(Strategy, AllCentralExploreAndExploit) {
  Ledger l = ledger_with({{"a", 1.0}, {"b", 2.0}});
  std::vector<Offer> offers{{"c", 1}, {"b", 2}, {"a", 1}, {"b", 3}};
  Rng rng(1);
  const Rng start = rng;
  auto all = choose_partners(Strategy::all, offers, l, 0.5, ExploitRule::tender, rng);
  EXPECT_EQ(all.partners, (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_FALSE(all.explored);
  EXPECT_TRUE(choose_partners(Strategy::central, offers, l, 0.5, ExploitRule::tender, rng).partners.empty());
  EXPECT_EQ(rng, start) << "all and central draw nothing";

  auto ex = choose_partners(Strategy::exploit, offers, l, 0.5, ExploitRule::tender, rng);
  EXPECT_EQ(ex.partners, (std::vector<std::string>{"b"}));
  EXPECT_FALSE(ex.explored);
  Rng one = start;
  (void)one.uniform();
  EXPECT_EQ(rng, one) << "exploit draws one uniform even with a lever";

  // Without beliefs exploit falls back to a random seller, and says so.
  Ledger empty;
  auto first = choose_partners(Strategy::exploit, offers, empty, 0.5, ExploitRule::tender, rng);
  ASSERT_EQ(first.partners.size(), 1u);
  EXPECT_TRUE(first.explored);

  // Explore is uniform over distinct sellers, however often each appears in the offers.
  std::map<std::string, int> seen;
  for (int i = 0; i < 30000; ++i) {
    auto c = choose_partners(Strategy::explore, offers, l, 0.5, ExploitRule::tender, rng);
    ASSERT_EQ(c.partners.size(), 1u);
    EXPECT_TRUE(c.explored);
    ++seen[c.partners[0]];
  }
  ASSERT_EQ(seen.size(), 3u);
  for (const auto& [s, n] : seen) EXPECT_NEAR(n, 10000, 4 * std::sqrt(30000 * (1.0 / 3) * (2.0 / 3))) << s;

  // No offers: nobody, still one draw.
  Rng before = rng;
  EXPECT_TRUE(choose_partners(Strategy::explore_exploit, {}, l, 0.5, ExploitRule::tender, rng).partners.empty());
  (void)before.uniform();
  EXPECT_EQ(rng, before);
}

// Acceptance 2: ε-greedy explores at the stated rate, and a seed fixes the sequence.
TEST(Strategy, EpsilonGreedyExploresAtTheStatedRate) {
  Ledger l = ledger_with({{"a", 1.0}, {"b", 2.0}, {"c", 3.0}, {"d", 4.0}});
  std::vector<Offer> offers{{"a", 1.0}, {"b", 2.5}, {"c", 3.0}, {"d", 4.5}};
  const std::string lever = offers[*adjudicate(offers, l, ExploitRule::tender)].seller;
  ASSERT_EQ(lever, "c");  // a and c are both 0 away from belief; c has the larger mean
  for (double eps : {0.1, 0.3}) {
    Rng rng(20240501);
    const int n = 20000;
    int explored = 0;
    for (int i = 0; i < n; ++i) {
      Rng expect = rng;
      (void)expect.uniform();
      auto c = choose_partners(Strategy::explore_exploit, offers, l, eps, ExploitRule::tender, rng);
      ASSERT_EQ(rng, expect) << "exactly one uniform() per call";
      ASSERT_EQ(c.partners.size(), 1u);
      if (c.explored) ++explored;
      else EXPECT_EQ(c.partners[0], lever);
    }
    const double se = std::sqrt(eps * (1 - eps) / n);
    EXPECT_NEAR(static_cast<double>(explored) / n, eps, 4 * se) << "epsilon " << eps;
  }
  // ε = 0 never explores, ε = 1 always does.
  Rng rng(3);
  for (int i = 0; i < 1000; ++i) {
    EXPECT_FALSE(choose_partners(Strategy::explore_exploit, offers, l, 0, ExploitRule::tender, rng).explored);
    EXPECT_TRUE(choose_partners(Strategy::explore_exploit, offers, l, 1, ExploitRule::tender, rng).explored);
  }
}

std::string partner_sequence(uint64_t seed, double eps, size_t n) {
  Ledger l = ledger_with({{"a", 1.0}, {"b", 2.0}});
  std::vector<Offer> offers{{"d", 0}, {"c", 0}, {"b", 2.0}, {"a", 3.0}};
  Rng rng(seed);
  std::string out;
  for (size_t i = 0; i < n; ++i) {
    auto c = choose_partners(Strategy::explore_exploit, offers, l, eps, ExploitRule::tender, rng);
    out += c.explored ? static_cast<char>(c.partners[0][0] - 'a' + 'A') : c.partners[0][0];
  }
  return out;
}

TEST(Strategy, EpsilonGreedySequenceIsFixedBySeed) {
  EXPECT_EQ(partner_sequence(77, 0.3, 200), partner_sequence(77, 0.3, 200));
  EXPECT_NE(partner_sequence(77, 0.3, 200), partner_sequence(78, 0.3, 200));
  // Pinned: explorations in capitals. A change means every fleet run's trades change.
  EXPECT_EQ(partner_sequence(77, 0.3, 40), "bDbbbCAbbbbBDAbbCbbDbCbbDBbbbbbbAbADbbbb");
}

// ---- Acceptance 3: a market whose best seller changes ----

struct MarketRun {
  std::vector<std::string> partners;  // per trade, "" when nobody
  Ledger ledger;
};

// Sellers a, b, c, d sell at fixed means plus uniform noise of ±0.1 (both in the offers and
// in the value of the trade itself); from trade `change` on, d's content is worth `d_after`.
MarketRun simulate_market(uint64_t seed, Strategy strategy, ExploitRule rule, double d_after,
                          size_t trades = 300, size_t change = 100, double eps = 0.1) {
  const std::vector<std::string> sellers{"a", "b", "c", "d"};
  Rng world = Rng(seed).fork(1), buyer = Rng(seed).fork(2);
  auto mean = [&](size_t s, size_t k) {
    static const double before[4] = {0.5, 0.6, 0.4, 0.2};
    return s == 3 && k >= change ? d_after : before[s];
  };
  auto draw = [&](size_t s, size_t k) { return mean(s, k) + (world.uniform() * 0.2 - 0.1); };
  MarketRun run;
  for (size_t k = 0; k < trades; ++k) {
    std::vector<Offer> offers;
    for (size_t s = 0; s < sellers.size(); ++s) offers.push_back({sellers[s], draw(s, k)});
    auto choice = choose_partners(strategy, offers, run.ledger, eps, rule, buyer);
    run.partners.push_back(choice.partners.empty() ? "" : choice.partners[0]);
    for (const std::string& p : choice.partners) {
      size_t s = static_cast<size_t>(p[0] - 'a');
      run.ledger.record_purchase({k, p, "", draw(s, k), {}});
    }
  }
  return run;
}

bool traded_with_d_after(const MarketRun& run, size_t change) {
  for (size_t k = change; k < run.partners.size(); ++k)
    if (run.partners[k] == "d") return true;
  return false;
}

bool belief_of_d_highest(const MarketRun& run) {
  auto d = run.ledger.beliefs.find("d");
  if (d == run.ledger.beliefs.end()) return false;
  for (const auto& [s, b] : run.ledger.beliefs)
    if (s != "d" && b.mean >= d->second.mean) return false;
  return true;
}

// Beliefs are sample means over the whole history (the paper's μ recursion), so the few
// post-change explorations of d (ε = 0.1 among 4 sellers: about 5 in 200 trades) must outweigh
// its pre-change record, which is long when d happened to be the first lever. With d jumping
// from 0.2 to 10 that holds in about 97% (tender) and 99% (best mean) of seeds; with smaller
// jumps sample means are too slow to notice for most seeds, whatever the exploit rule.
constexpr double kDAfter = 10.0;

TEST(Market, ExploreExploitFindsTheSellerThatImproved) {
  for (ExploitRule rule : {ExploitRule::tender, ExploitRule::best_mean}) {
    for (uint64_t seed = 1; seed <= 6; ++seed) {
      auto run = simulate_market(seed, Strategy::explore_exploit, rule, kDAfter);
      EXPECT_TRUE(traded_with_d_after(run, 100)) << exploit_rule_name(rule) << " seed " << seed;
      EXPECT_TRUE(belief_of_d_highest(run)) << exploit_rule_name(rule) << " seed " << seed;
      EXPECT_EQ(run.ledger.trades, 300u);
    }
    // Over many seeds, as a rate: a broken explorer or adjudicator falls well below.
    int found = 0;
    const int seeds = 500;
    for (uint64_t seed = 1000; seed < 1000 + seeds; ++seed) {
      auto run = simulate_market(seed, Strategy::explore_exploit, rule, kDAfter);
      found += traded_with_d_after(run, 100) && belief_of_d_highest(run);
    }
    EXPECT_GE(found, rule == ExploitRule::tender ? 0.93 * seeds : 0.97 * seeds) << exploit_rule_name(rule);
  }
}

TEST(Market, BestMeanExploitsTheImprovedSellerOnceItKnows) {
  // Once d's belief leads, best-mean exploitation trades with d: in the last 50 trades, d is
  // chosen at least as often as exploitation (90%) less a margin.
  for (uint64_t seed = 1; seed <= 6; ++seed) {
    auto run = simulate_market(seed, Strategy::explore_exploit, ExploitRule::best_mean, kDAfter);
    ASSERT_TRUE(belief_of_d_highest(run)) << seed;
    int d = 0;
    for (size_t k = 250; k < 300; ++k) d += run.partners[k] == "d";
    EXPECT_GE(d, 40) << seed;
  }
}

TEST(Market, PureExploitNeverLeavesItsFirstSeller) {
  int locked_elsewhere = 0;
  for (ExploitRule rule : {ExploitRule::tender, ExploitRule::best_mean}) {
    for (uint64_t seed = 1; seed <= 40; ++seed) {
      auto run = simulate_market(seed, Strategy::exploit, rule, kDAfter);
      ASSERT_FALSE(run.partners[0].empty());
      if (run.partners[0] == "d") continue;
      ++locked_elsewhere;
      for (size_t k = 0; k < run.partners.size(); ++k) {
        EXPECT_NE(run.partners[k], "d") << exploit_rule_name(rule) << " seed " << seed << " trade " << k;
        EXPECT_EQ(run.partners[k], run.partners[0]);
      }
      EXPECT_EQ(run.ledger.beliefs.count("d"), 0u);
    }
  }
  // The first trade is uniform over 4 sellers: about 60 of the 80 runs start elsewhere.
  EXPECT_GT(locked_elsewhere, 40);
}

TEST(Market, SameSeedSameMarket) {
  auto a = simulate_market(31, Strategy::explore_exploit, ExploitRule::tender, kDAfter);
  auto b = simulate_market(31, Strategy::explore_exploit, ExploitRule::tender, kDAfter);
  EXPECT_EQ(a.partners, b.partners);
  EXPECT_EQ(a.ledger.serialize(), b.ledger.serialize());
}

}  // namespace
}  // namespace xmap
