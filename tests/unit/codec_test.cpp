#include "xmap/model/codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "test_util.h"
#include "xmap/model/base64.h"

namespace xmap {
namespace {

std::span<const uint8_t> bytes_of(const std::string& s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

TEST(Uuid, ParsesAndPrintsCanonically) {
  auto u = Uuid::parse("0123ABCD-4567-89ab-cdef-0123456789AB");
  ASSERT_TRUE(u);
  EXPECT_EQ(u->to_string(), "0123abcd-4567-89ab-cdef-0123456789ab");
  EXPECT_FALSE(Uuid::parse("0123abcd-4567-89ab-cdef-0123456789a"));
  EXPECT_FALSE(Uuid::parse("0123abcd+4567-89ab-cdef-0123456789ab"));
  EXPECT_FALSE(Uuid::parse("0123abcg-4567-89ab-cdef-0123456789ab"));
  EXPECT_FALSE(Uuid::parse("{0123abcd-4567-89ab-cdef-0123456789a}"));
}

TEST(Uuid, RandomIsVersion4) {
  std::mt19937_64 rng(1);
  Uuid u = Uuid::random(rng);
  EXPECT_EQ(u.to_string()[14], '4');
  EXPECT_NE(Uuid::random(rng), u);
}

TEST(Base64, RoundTripsAndIsStrict) {
  std::mt19937_64 rng(2);
  for (size_t n = 0; n < 40; ++n) {
    std::vector<uint8_t> in(n);
    for (auto& b : in) b = static_cast<uint8_t>(rng());
    std::string enc;
    base64_encode(in, enc);
    std::vector<uint8_t> out;
    ASSERT_TRUE(base64_decode(enc, out)) << enc;
    EXPECT_EQ(out, in);
  }
  std::vector<uint8_t> out;
  EXPECT_FALSE(base64_decode("AAE", out));      // length
  EXPECT_FALSE(base64_decode("AA=A", out));     // misplaced padding
  EXPECT_FALSE(base64_decode("AB==", out));     // non-zero unused bits
  EXPECT_FALSE(base64_decode("A*AA", out));     // alphabet
  EXPECT_TRUE(base64_decode("AA==", out));
}

TEST(Codec, RoundTripsANode) {
  std::mt19937_64 rng(3);
  Node n = testing::make_node(rng, 16, 3);
  ASSERT_TRUE(canonicalize(n).ok());
  std::string blob = encode(n);
  auto back = decode_node(bytes_of(blob));
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(*back, n);
  EXPECT_EQ(encode(*back), blob);
}

TEST(Codec, CanonicalFormIsIndependentOfInputOrderAndSign) {
  std::mt19937_64 rng(4);
  Node a = testing::make_node(rng, 4, 3);
  Node b = a;
  std::reverse(b.edges.begin(), b.edges.end());
  b.edges[0].pose.rotation.coeffs() = -b.edges[0].pose.rotation.coeffs();  // same rotation
  b.edges[1].pose.translation.y() = -0.0;
  ASSERT_TRUE(canonicalize(a).ok());
  ASSERT_TRUE(canonicalize(b).ok());
  EXPECT_EQ(encode(a), encode(b));
}

TEST(Codec, RejectsBadNodes) {
  std::mt19937_64 rng(5);
  auto bad = [&](auto mutate, const char* what) {
    Node n = testing::make_node(rng, 4, 2);
    mutate(n);
    Status s = canonicalize(n);
    EXPECT_EQ(s.code(), Code::invalid) << what;
    return s.message();
  };
  bad([](Node& n) { n.edges[0].pose.translation.x() = std::nan(""); }, "nan");
  bad([](Node& n) { n.edges[0].pose.rotation = Eigen::Quaterniond(1, 1, 0, 0); }, "non-unit");
  bad([](Node& n) { n.edges[1] = n.edges[0]; }, "duplicate edge");
  bad([](Node& n) { n.edges[0].to = n.id; }, "self edge");
  bad([](Node& n) { n.agent = "robot one"; }, "agent");
  bad([](Node& n) { n.descriptors.data.pop_back(); }, "descriptor size");
  bad([](Node& n) { n.keypoints.pop_back(); }, "keypoints");
  bad([](Node& n) { n.landmarks.push_back({0, {1, 1, 1}}); }, "landmark order");
  bad([](Node& n) { n.product = std::string("a\nb"); }, "product");
  bad([](Node& n) { n.product = std::string("\xc3\x28"); }, "utf-8");
  bad([](Node& n) { n.quality["Bad Key"] = 1; }, "quality key");
  bad([](Node& n) {
    Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Identity();
    c(0, 1) = 0.5;
    n.edges[0].covariance = c;
  }, "asymmetric covariance");
}

TEST(Codec, DecoderRejectsEveryNonCanonicalByte) {
  std::mt19937_64 rng(6);
  Node n = testing::make_node(rng, 2, 2);
  ASSERT_TRUE(canonicalize(n).ok());
  std::string blob = encode(n);
  // Truncation anywhere, and a trailing byte, are refused.
  for (size_t len = 0; len < blob.size(); ++len)
    EXPECT_FALSE(decode_node(bytes_of(blob.substr(0, len))).ok()) << len;
  EXPECT_FALSE(decode_node(bytes_of(blob + '\0')).ok());
  // Every single-byte change either fails to decode or decodes to something that re-encodes to
  // exactly the changed bytes (a different but canonical node): the decoder accepts nothing the
  // encoder would not write.
  for (size_t i = 0; i < blob.size(); ++i) {
    std::string m = blob;
    m[i] = static_cast<char>(m[i] ^ 0x41);
    auto d = decode_node(bytes_of(m));
    if (d.ok()) {
      EXPECT_EQ(encode(*d), m) << "byte " << i;
    }
  }
}

TEST(Codec, RejectsNegativeZeroAndWrongSignOnDecode) {
  Node n;
  n.id = *Uuid::parse("11111111-1111-4111-8111-111111111111");
  n.agent = "a";
  Edge e;
  e.to = *Uuid::parse("22222222-2222-4222-8222-222222222222");
  n.edges.push_back(e);
  ASSERT_TRUE(canonicalize(n).ok());
  std::string blob = encode(n);
  // The identity rotation's qw is the f64 after the edge's target, kind, flag and translation.
  size_t qw = blob.size() - 4 * 8;
  std::string neg = blob;
  double minus_one = -1.0;
  std::memcpy(neg.data() + qw, &minus_one, 8);
  EXPECT_FALSE(decode_node(bytes_of(neg)).ok());
  std::string negzero = blob;
  double mz = -0.0;
  std::memcpy(negzero.data() + qw - 8, &mz, 8);  // tz
  EXPECT_FALSE(decode_node(bytes_of(negzero)).ok());
}

TEST(Codec, TombstonesRoundTrip) {
  std::mt19937_64 rng(7);
  Tombstone plain{Uuid::random(rng), std::nullopt};
  auto p = decode_tombstone(bytes_of(encode(plain)));
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(*p, plain);
  Tombstone sup{Uuid::random(rng), Tombstone::Supersession{Uuid::random(rng), {}}};
  sup.superseded->pose.translation = Eigen::Vector3d(0.5, 0, 0);
  ASSERT_TRUE(canonicalize(sup).ok());
  auto s = decode_tombstone(bytes_of(encode(sup)));
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_EQ(*s, sup);
  Tombstone self{sup.id, Tombstone::Supersession{sup.id, {}}};
  EXPECT_FALSE(canonicalize(self).ok());
}

TEST(Codec, MatchListsAndPathMemoryRoundTrip) {
  std::mt19937_64 rng(11);
  MatchList list{Uuid::random(rng), {}};
  for (int i = 0; i < 3; ++i) {
    Match m{Uuid::random(rng), 0.25f * float(i + 1), uint32_t(40 + i), {}};
    m.pose.translation = Eigen::Vector3d(i, -0.0, 2);
    m.pose.rotation = Eigen::Quaterniond(-1, 0, 0, 0);  // canonicalised to +1
    list.matches.push_back(m);
  }
  ASSERT_TRUE(canonicalize(list).ok());
  std::string bytes = encode(list);
  auto back = decode_matches(bytes_of(bytes));
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(*back, list);
  // Every single-byte corruption is refused or decodes to something that re-encodes exactly.
  for (size_t i = 0; i < bytes.size(); ++i) {
    std::string bad = bytes;
    bad[i] = static_cast<char>(bad[i] ^ 0x40);
    auto d = decode_matches(bytes_of(bad));
    if (d.ok()) {
      EXPECT_EQ(encode(*d), bad) << "byte " << i;
    }
  }
  MatchList self{list.id, {Match{list.id, 0.5f, 20, {}}}};
  EXPECT_FALSE(canonicalize(self).ok());
  MatchList twice{list.id, {list.matches[0], list.matches[0]}};
  EXPECT_FALSE(canonicalize(twice).ok());

  PathMemory mem{Uuid::random(rng), {{"robot1", 3}, {"robot2", 9}}};
  ASSERT_TRUE(canonicalize(mem).ok());
  EXPECT_EQ(mem.total(), 12u);
  auto m2 = decode_memory(bytes_of(encode(mem)));
  ASSERT_TRUE(m2.ok()) << m2.status().message();
  EXPECT_EQ(*m2, mem);
  PathMemory zero{mem.id, {{"robot1", 0}}};
  EXPECT_FALSE(canonicalize(zero).ok());
}

}  // namespace
}  // namespace xmap
