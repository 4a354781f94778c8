// The sampling policy S (Section V-C): down-sampled nodes, the XSMP encoding, the budget.
#include "xmap/market/sampling.h"

#include <gtest/gtest.h>

#include <cstring>
#include <random>
#include <set>

#include "test_util.h"
#include "xmap/model/codec.h"
#include "xmap/rng.h"

namespace xmap {
namespace {

using namespace std::string_literals;

// A canonical node with `features` features, landmarks on every third, edges and a product.
Node feature_node(std::mt19937_64& ids, Rng& r, uint32_t features) {
  Node n = testing::make_node(ids, features, 2);
  n.landmarks.clear();
  for (uint32_t i = 0; i < features; ++i)
    if (i % 3 == 2) n.landmarks.push_back({i, Eigen::Vector3f(float(i), 1, 2)});
  n.quality["vo_inliers"] = static_cast<double>(r.below(500));
  EXPECT_TRUE(canonicalize(n).ok());
  return n;
}

TEST(Sampling, DownsampleKeepsLandmarkedFeaturesFirstAndStaysConsistent) {
  std::mt19937_64 ids(1);
  Rng r(1);
  Node n = feature_node(ids, r, 10);  // landmarks at 2, 5, 8
  Node d = downsample(n, 4);
  EXPECT_TRUE(d.edges.empty());
  EXPECT_EQ(d.id, n.id);
  EXPECT_EQ(d.agent, n.agent);
  EXPECT_EQ(d.time, n.time);
  EXPECT_EQ(d.product, n.product);
  EXPECT_EQ(d.quality, n.quality);
  // Kept: 2, 5, 8 (landmarks) and 0 (lowest other index), in original order: 0, 2, 5, 8.
  ASSERT_EQ(d.descriptors.count(), 4u);
  ASSERT_EQ(d.keypoints.size(), 4u);
  const uint32_t kept[] = {0, 2, 5, 8};
  for (uint32_t k = 0; k < 4; ++k) {
    EXPECT_EQ(d.keypoints[k], n.keypoints[kept[k]]);
    EXPECT_EQ(0, std::memcmp(d.descriptors.data.data() + k * 32, n.descriptors.data.data() + kept[k] * 32, 32));
  }
  ASSERT_EQ(d.landmarks.size(), 3u);
  EXPECT_EQ(d.landmarks[0].keypoint, 1u);
  EXPECT_EQ(d.landmarks[0].position, n.landmarks[0].position);
  EXPECT_EQ(d.landmarks[1].keypoint, 2u);
  EXPECT_EQ(d.landmarks[2].keypoint, 3u);
  EXPECT_TRUE(canonicalize(d).ok());

  // Fewer slots than landmarks: the first landmarks win.
  Node two = downsample(n, 2);
  ASSERT_EQ(two.keypoints.size(), 2u);
  EXPECT_EQ(two.keypoints[0], n.keypoints[2]);
  EXPECT_EQ(two.keypoints[1], n.keypoints[5]);
  EXPECT_EQ(two.landmarks.size(), 2u);
  EXPECT_TRUE(canonicalize(two).ok());

  // 0 keeps all; so does a limit above the count.
  Node all = downsample(n, 0);
  EXPECT_EQ(all.descriptors, n.descriptors);
  EXPECT_EQ(all.landmarks, n.landmarks);
  EXPECT_TRUE(all.edges.empty());
  EXPECT_EQ(downsample(n, 50).keypoints, n.keypoints);

  // Descriptors without keypoints stay without.
  Node bare = n;
  bare.keypoints.clear();
  bare.landmarks.clear();
  Node bd = downsample(bare, 3);
  EXPECT_EQ(bd.descriptors.count(), 3u);
  EXPECT_TRUE(bd.keypoints.empty());
  EXPECT_TRUE(canonicalize(bd).ok());
}

TEST(Sampling, EncodeDecodeRoundTrip) {
  std::mt19937_64 ids(2);
  Rng r(2);
  Sample s;
  EXPECT_EQ(encode_sample(s), std::string("XSMP\x01\0\0\0\0", 9));
  for (int i = 0; i < 5; ++i) s.nodes.push_back(downsample(feature_node(ids, r, 6 + i), 0));
  std::string bytes = encode_sample(s);
  // Layout: header, then per node a length and exactly the codec's bytes.
  ASSERT_GE(bytes.size(), 13u);
  uint32_t count, len;
  std::memcpy(&count, bytes.data() + 5, 4);
  std::memcpy(&len, bytes.data() + 9, 4);
  EXPECT_EQ(count, 5u);
  EXPECT_EQ(bytes.substr(13, len), encode(s.nodes[0]));
  auto back = decode_sample(bytes, 5);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(*back, s);
}

TEST(Sampling, DecodeIsStrict) {
  std::mt19937_64 ids(3);
  Rng r(3);
  Sample s;
  for (int i = 0; i < 3; ++i) s.nodes.push_back(downsample(feature_node(ids, r, 4), 0));
  const std::string good = encode_sample(s);
  ASSERT_TRUE(decode_sample(good, 3).ok());
  uint32_t len0;
  std::memcpy(&len0, good.data() + 9, 4);
  auto with_u32 = [&](size_t at, uint32_t v) {
    std::string b = good;
    std::memcpy(b.data() + at, &v, 4);
    return b;
  };
  Sample dup = s;
  dup.nodes[2] = dup.nodes[0];
  std::string bad_node = good;
  bad_node[13] = 'Y';  // the first node's magic
  struct Case {
    std::string bytes, what;
    size_t max = 3;
  };
  const std::vector<Case> cases{
      {"", "truncated header"},
      {good.substr(0, 8), "truncated header"},
      {"XSMQ" + good.substr(4), "bad magic"},
      {good.substr(0, 4) + "\x02" + good.substr(5), "unknown version"},
      {good, "more than the limit", 2},
      {with_u32(5, 4), "truncated at the length of node 3", 4},
      {with_u32(9, uint32_t(good.size())), "runs past the end"},
      {with_u32(9, uint32_t(kMaxNodeBlob + 1)), "exceeds the limit"},
      {with_u32(9, len0 - 1), "node 0:"},
      {good.substr(0, good.size() - 1), "runs past the end"},
      {good + "\0"s, "1 trailing bytes"},
      {with_u32(5, 2), "trailing bytes"},
      {bad_node, "node 0:"},
      {encode_sample(dup), "node 2 repeats id"},
  };
  for (const Case& c : cases) {
    auto d = decode_sample(c.bytes, c.max);
    ASSERT_FALSE(d.ok()) << c.what;
    EXPECT_EQ(d.status().code(), Code::invalid);
    EXPECT_NE(d.status().message().find(c.what), std::string::npos)
        << "want '" << c.what << "' in: " << d.status().message();
  }
}

TEST(Sampling, RanksByValueThenIdAndSkipsWhatDoesNotFit) {
  std::mt19937_64 ids(4);
  Rng r(4);
  std::vector<Node> nodes;
  for (uint32_t f : {40u, 4u, 40u, 4u}) nodes.push_back(feature_node(ids, r, f));
  std::vector<double> values{5, 3, 9, 5};
  SampleOptions o;
  auto all = make_sample(nodes, values, o);
  ASSERT_TRUE(all.ok());
  // 9 first, then the two 5s by id, then 3.
  std::vector<Uuid> want{nodes[2].id, std::min(nodes[0].id, nodes[3].id), std::max(nodes[0].id, nodes[3].id),
                         nodes[1].id};
  ASSERT_EQ(all->nodes.size(), 4u);
  for (size_t i = 0; i < 4; ++i) EXPECT_EQ(all->nodes[i].id, want[i]);
  for (const Node& n : all->nodes) EXPECT_TRUE(n.edges.empty());

  // A budget with room for the best (big) node and one small one but not a second big one:
  // the other big node is skipped and the small ones tried.
  const size_t big = encode(downsample(nodes[2], 0)).size() + 4;
  const size_t small = encode(downsample(nodes[1], 0)).size() + 4;
  ASSERT_GT(big, 2 * small);
  o.budget_bytes = kSampleHeaderBytes + big + small + 10;
  auto some = make_sample(nodes, values, o);
  ASSERT_TRUE(some.ok());
  ASSERT_EQ(some->nodes.size(), 2u);
  EXPECT_EQ(some->nodes[0].id, nodes[2].id);
  EXPECT_EQ(some->nodes[1].id, nodes[3].id) << "the small node of value 5";
  EXPECT_LE(encode_sample(*some).size(), o.budget_bytes);

  // max_features shrinks every node, so more fit.
  o.max_features = 4;
  auto shrunk = make_sample(nodes, values, o);
  ASSERT_TRUE(shrunk.ok());
  EXPECT_EQ(shrunk->nodes.size(), 4u);
  for (const Node& n : shrunk->nodes) EXPECT_LE(n.descriptors.count(), 4u);
}

TEST(Sampling, NeverOverBudget) {
  std::mt19937_64 ids(5);
  Rng r(5);
  std::vector<Node> nodes;
  std::vector<double> values;
  for (int i = 0; i < 60; ++i) {
    nodes.push_back(feature_node(ids, r, static_cast<uint32_t>(r.below(120))));
    values.push_back(static_cast<double>(r.below(8)));  // many ties
  }
  size_t checked = 0;
  for (size_t budget = 0; budget < 40000; budget += 1 + r.below(300)) {
    for (size_t overhead : {size_t{0}, size_t{5}, size_t{700}}) {
      for (uint32_t maxf : {0u, 1u, 16u}) {
        SampleOptions o{budget, overhead, maxf};
        auto s = make_sample(nodes, values, o);
        if (budget < kSampleHeaderBytes + overhead) {
          ASSERT_FALSE(s.ok()) << budget;
          EXPECT_EQ(s.status().code(), Code::invalid);
          continue;
        }
        ASSERT_TRUE(s.ok()) << s.status().message();
        const std::string bytes = encode_sample(*s);
        ASSERT_LE(bytes.size() + overhead, budget) << "budget " << budget << " overhead " << overhead;
        // Greedy and maximal: every node left out would not have fitted on top.
        std::set<Uuid> in;
        for (const Node& n : s->nodes) in.insert(n.id);
        for (const Node& n : nodes)
          if (!in.count(n.id)) {
            ASSERT_GT(bytes.size() + overhead + 4 + encode(downsample(n, maxf)).size(), budget);
          }
        // In rank order.
        for (size_t i = 1; i < s->nodes.size(); ++i) {
          auto v = [&](const Uuid& id) {
            for (size_t k = 0; k < nodes.size(); ++k)
              if (nodes[k].id == id) return values[k];
            return -1.0;
          };
          double a = v(s->nodes[i - 1].id), b = v(s->nodes[i].id);
          ASSERT_TRUE(a > b || (a == b && s->nodes[i - 1].id < s->nodes[i].id));
        }
        auto back = decode_sample(bytes, nodes.size());
        ASSERT_TRUE(back.ok()) << back.status().message();
        EXPECT_EQ(*back, *s);
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 500u);
  // The same inputs give the same bytes.
  SampleOptions o{9000, 100, 8};
  EXPECT_EQ(encode_sample(*make_sample(nodes, values, o)), encode_sample(*make_sample(nodes, values, o)));
}

TEST(Sampling, RejectsBadInput) {
  std::mt19937_64 ids(6);
  Rng r(6);
  std::vector<Node> nodes{feature_node(ids, r, 3), feature_node(ids, r, 3)};
  std::vector<double> one{1};
  EXPECT_EQ(make_sample(nodes, one, {}).status().code(), Code::invalid);
  std::vector<double> nan{1, std::nan("")};
  EXPECT_EQ(make_sample(nodes, nan, {}).status().code(), Code::invalid);
  std::vector<double> two{1, 2};
  std::vector<Node> dup{nodes[0], nodes[0]};
  auto d = make_sample(dup, two, {});
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("appears twice"), std::string::npos);
  std::vector<Node> bad = nodes;
  bad[1].agent = "no spaces allowed";
  auto b = make_sample(bad, two, {});
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), Code::invalid);
  EXPECT_NE(b.status().message().find(bad[1].id.to_string()), std::string::npos);
  // Even when the budget leaves no room for it, a bad node is reported.
  SampleOptions tiny{kSampleHeaderBytes, 0, 0};
  EXPECT_FALSE(make_sample(bad, two, tiny).ok());
  // An empty sample is fine when the header fits exactly.
  auto e = make_sample({}, {}, tiny);
  ASSERT_TRUE(e.ok());
  EXPECT_TRUE(e->nodes.empty());
}

}  // namespace
}  // namespace xmap
