// Beliefs and the ledger (Sections V-B and VI-B): Welford's recursion, purchases and sales,
// and the canonical JSON text the caller persists.
#include "xmap/market/beliefs.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "xmap/rng.h"

namespace xmap {
namespace {

Uuid id_of(uint64_t n) {
  Uuid u;
  for (int i = 0; i < 8; ++i) u.bytes[15 - i] = static_cast<uint8_t>(n >> (8 * i));
  return u;
}

TEST(Belief, WelfordMatchesTheTwoPassFormulas) {
  Belief b;
  EXPECT_EQ(b.variance(), 0.0);
  b.observe(4);
  EXPECT_EQ(b.count, 1u);
  EXPECT_EQ(b.mean, 4.0);
  EXPECT_EQ(b.m2, 0.0);
  EXPECT_EQ(b.variance(), 0.0);
  const std::vector<double> xs{4, 7, 13, 16, 1e-3, 250.5};
  Belief w;
  for (double x : xs) w.observe(x);
  double mean = 0;
  for (double x : xs) mean += x;
  mean /= static_cast<double>(xs.size());
  double ss = 0;
  for (double x : xs) ss += (x - mean) * (x - mean);
  EXPECT_NEAR(w.mean, mean, 1e-12);
  EXPECT_NEAR(w.m2, ss, 1e-9);
  EXPECT_NEAR(w.variance(), ss / 5, 1e-9);
  // The paper's recursion, literally: σ_k = σ_{k-1} + (m − μ_{k-1})(m − μ_k).
  double mu = 0, sigma = 0;
  for (size_t k = 0; k < xs.size(); ++k) {
    double prev = mu;
    mu = prev + (xs[k] - prev) / static_cast<double>(k + 1);
    sigma += (xs[k] - prev) * (xs[k] - mu);
  }
  EXPECT_EQ(w.mean, mu);
  EXPECT_EQ(w.m2, sigma);
}

TEST(Ledger, PurchaseUpdatesBeliefsRecordAndA) {
  Ledger l;
  l.record_purchase({1, "r2", "BROAD/01", 3.0, {id_of(2), id_of(1)}});
  l.record_purchase({2, "r2", "", 5.0, {id_of(3)}});
  l.record_purchase({3, "r3", "BROAD/01", std::nan(""), {id_of(1)}});
  EXPECT_EQ(l.trades, 3u);
  ASSERT_EQ(l.record.size(), 3u);
  EXPECT_EQ(l.record[2].value, 0.0) << "a NaN price is recorded as 0";
  EXPECT_EQ(l.beliefs["r2"].count, 2u);
  EXPECT_EQ(l.beliefs["r2"].mean, 4.0);
  EXPECT_EQ(l.beliefs["r3"].mean, 0.0);
  EXPECT_EQ(l.product_beliefs.size(), 2u);
  EXPECT_EQ((l.product_beliefs[{"BROAD/01", "r2"}].count), 1u);
  EXPECT_EQ((l.product_beliefs[{"BROAD/01", "r2"}].mean), 3.0);
  EXPECT_EQ(l.purchased["BROAD/01"], (std::set<Uuid>{id_of(1), id_of(2)}));
  EXPECT_EQ(l.purchased["*"], (std::set<Uuid>{id_of(3)}));
}

TEST(Ledger, SalesCountOnlyOwnNodes) {
  Ledger l;
  l.record_purchase({1, "r2", "BROAD/01", 3.0, {id_of(7)}});
  std::vector<Uuid> sold{id_of(1), id_of(7), id_of(2)};
  l.record_sale("r4", "BROAD/01", sold);
  l.record_sale("r4", "BROAD/02", std::vector<Uuid>{id_of(7)});
  l.record_sale("r5", "", std::vector<Uuid>{id_of(9)});
  EXPECT_EQ(l.sold["BROAD/01"], (std::set<Uuid>{id_of(1), id_of(2)}));
  EXPECT_EQ(l.sold.count("BROAD/02"), 0u) << "reselling foreign nodes adds no product sales";
  EXPECT_EQ(l.sold["*"], (std::set<Uuid>{id_of(9)}));
  EXPECT_EQ(l.sales_to["r4"], 2u);
  EXPECT_EQ(l.sales_to["r5"], 1u);
  EXPECT_EQ(l.trades, 1u) << "sales are not purchases";
}

TEST(Ledger, HugeValuesAreClampedSoM2StaysFinite) {
  Ledger l;
  for (double v : {1e300, -1e300, 1e300, std::numeric_limits<double>::infinity()})
    l.record_purchase({1, "r2", "", v, {}});
  EXPECT_EQ(l.record[0].value, Ledger::kMaxValue);
  EXPECT_EQ(l.record[1].value, -Ledger::kMaxValue);
  EXPECT_EQ(l.record[3].value, 0.0) << "infinity is not a price at all";
  EXPECT_TRUE(std::isfinite(l.beliefs["r2"].m2));
  auto back = Ledger::parse(l.serialize());
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_TRUE(*back == l);
}

TEST(Ledger, RecordIsBounded) {
  Ledger l;
  l.max_record = 3;
  for (uint64_t k = 1; k <= 10; ++k) l.record_purchase({k, "r2", "", static_cast<double>(k), {}});
  ASSERT_EQ(l.record.size(), 3u);
  EXPECT_EQ(l.record.front().trade, 8u);
  EXPECT_EQ(l.record.back().trade, 10u);
  EXPECT_EQ(l.beliefs["r2"].count, 10u) << "beliefs keep the whole history";
  EXPECT_EQ(l.beliefs["r2"].mean, 5.5);
  EXPECT_EQ(Ledger().max_record, 10000u);
}

Ledger random_ledger(uint64_t seed) {
  Rng r(seed);
  std::mt19937_64 ids(seed);
  Ledger l;
  const char* sellers[] = {"robot1", "robot2", "r\"3\\", "z"};
  const char* products[] = {"BROAD/01", "BROAD/02", "gps/-1/4", "caf\xc3\xa9 line\t2", ""};
  for (int k = 0; k < 40; ++k) {
    Measurement m;
    m.trade = static_cast<uint64_t>(k) * 3;
    m.seller = sellers[r.below(4)];
    m.product = products[r.below(5)];
    // Awkward reals: tiny, huge, negative, fractional, integral, negative zero.
    switch (r.below(6)) {
      case 0: m.value = r.uniform() * 1e-300; break;
      case 1: m.value = r.uniform() * 1e300; break;
      case 2: m.value = -r.uniform(); break;
      case 3: m.value = 0.1 + r.uniform(); break;
      case 4: m.value = static_cast<double>(r.below(1000)); break;
      default: m.value = -0.0;
    }
    for (size_t n = r.below(4); n > 0; --n) m.nodes.push_back(Uuid::random(ids));
    l.record_purchase(m);
    if (r.below(3) == 0) {
      std::vector<Uuid> own{Uuid::random(ids), Uuid::random(ids)};
      l.record_sale(sellers[r.below(4)], products[r.below(5)], own);
    }
  }
  return l;
}

TEST(Ledger, SerializeRoundTripsAndIsByteStable) {
  Ledger empty;
  EXPECT_EQ(empty.serialize(),
            "{\"beliefs\":{},\"max_record\":10000,\"product_beliefs\":{},\"purchased\":{},\"record\":[],"
            "\"sales_to\":{},\"sold\":{},\"trades\":0,\"version\":1}\n");
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    Ledger l = random_ledger(seed);
    std::string text = l.serialize();
    auto back = Ledger::parse(text);
    ASSERT_TRUE(back.ok()) << back.status().message() << "\n" << text;
    EXPECT_TRUE(*back == l) << seed;
    EXPECT_EQ(back->serialize(), text);
    EXPECT_EQ(random_ledger(seed).serialize(), text);
  }
}

TEST(Ledger, SerializeFormat) {
  Ledger l;
  l.record_purchase({7, "r2", "BROAD/01", 0.1, {id_of(1)}});
  l.record_sale("r3", "BROAD/02", std::vector<Uuid>{id_of(2)});
  EXPECT_EQ(l.serialize(),
            "{\"beliefs\":{\"r2\":{\"count\":1,\"m2\":0,\"mean\":0.10000000000000001}},\"max_record\":10000,"
            "\"product_beliefs\":{\"BROAD/01\":{\"r2\":{\"count\":1,\"m2\":0,\"mean\":0.10000000000000001}}},"
            "\"purchased\":{\"BROAD/01\":[\"00000000-0000-0000-0000-000000000001\"]},"
            "\"record\":[{\"nodes\":[\"00000000-0000-0000-0000-000000000001\"],\"product\":\"BROAD/01\","
            "\"seller\":\"r2\",\"trade\":7,\"value\":0.10000000000000001}],\"sales_to\":{\"r3\":1},"
            "\"sold\":{\"BROAD/02\":[\"00000000-0000-0000-0000-000000000002\"]},\"trades\":1,\"version\":1}\n");
}

// Replaces the first occurrence of `from` in `text`; the test fails if there is none.
std::string edit(std::string text, const std::string& from, const std::string& to) {
  size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

TEST(Ledger, ParseIsStrictAndNamesTheField) {
  Ledger l;
  l.record_purchase({7, "r2", "BROAD/01", 2.5, {id_of(1)}});
  l.record_purchase({8, "r2", "BROAD/01", 3.5, {id_of(2)}});
  l.record_sale("r3", "BROAD/02", std::vector<Uuid>{id_of(3)});
  const std::string good = l.serialize();
  ASSERT_TRUE(Ledger::parse(good).ok());
  struct Case {
    std::string text, field;
  };
  const std::string uuid1 = "\"00000000-0000-0000-0000-000000000001\"";
  const std::vector<Case> cases{
      {"", "not JSON"},
      {"[1]", "document"},
      {"{\"version\":1}", "beliefs"},
      {edit(good, "\"version\":1", "\"version\":2"), "version"},
      {edit(good, "\"version\":1", "\"version\":\"1\""), "version"},
      {edit(good, ",\"version\":1}", "}"), "version"},
      {edit(good, "\"trades\":2", "\"trades\":-2"), "trades is negative"},
      {edit(good, "\"trades\":2", "\"trades\":2.5"), "trades is not an integer"},
      {edit(good, "\"trades\":2", "\"trades\":2,\"extra\":0"), "ledger.extra"},
      {edit(good, "\"trades\":2", "\"trades\":2,\"trades\":3"), "'trades' appears twice"},
      {edit(good, "\"count\":2", "\"count\":-1"), "beliefs.r2.count"},
      {edit(good, "\"m2\":0.5", "\"m2\":-0.5"), "beliefs.r2.m2 is negative"},
      {edit(good, "\"m2\":0.5", "\"m2\":null"), "beliefs.r2.m2"},
      {edit(good, "\"mean\":3", "\"mean\":1e999"), "number overflow parsing '1e999'"},
      {edit(good, "\"mean\":3", "\"mean\":1e101"), "beliefs.r2.mean is beyond"},
      {edit(good, "\"value\":2.5", "\"value\":-2e100"), "record[0].value is beyond"},
      {edit(good, "\"mean\":3", "\"mean\":NaN"), "not JSON"},
      {edit(good, "\"count\":2", "\"count\":1"), "beliefs.r2.m2"},
      {edit(good, "\"m2\":0.5,\"mean\":3}", "\"m2\":0.5}"), "beliefs.r2.mean is missing"},
      {edit(good, "\"BROAD/01\":{\"r2\"", "\"\":{\"r2\""), "product_beliefs."},
      {edit(good, "\"BROAD/01\":{\"r2\":{\"count\":2", "\"BROAD/01\":{\"r2\":{\"count\":\"2\""),
       "product_beliefs.BROAD/01.r2.count"},
      {edit(good, uuid1, "\"00000000-0000-0000-0000-00000000000g\""), "purchased.BROAD/01[0] is not a UUID"},
      {edit(good, "[" + uuid1, "[" + uuid1 + "," + uuid1), "purchased.BROAD/01 lists"},
      {edit(good, "\"trade\":7", "\"trade\":true"), "record[0].trade"},
      {edit(good, "\"value\":2.5", "\"value\":\"x\""), "record[0].value"},
      {edit(good, "\"seller\":\"r2\",\"trade\":7", "\"seller\":2,\"trade\":7"), "record[0].seller"},
      {edit(good, "\"max_record\":10000", "\"max_record\":1"), "record has 2 entries"},
      {edit(good, "\"r3\":1", "\"r3\":-1"), "sales_to.r3 is negative"},
      {edit(good, "\"sold\":{", "\"sold\":{\"x\":7,"), "sold.x is not an array"},
      {good + "x", "not JSON"},
  };
  for (const Case& c : cases) {
    auto r = Ledger::parse(c.text);
    ASSERT_FALSE(r.ok()) << c.text;
    EXPECT_EQ(r.status().code(), Code::invalid);
    EXPECT_NE(r.status().message().find(c.field), std::string::npos)
        << "want '" << c.field << "' in: " << r.status().message();
  }
}

}  // namespace
}  // namespace xmap
