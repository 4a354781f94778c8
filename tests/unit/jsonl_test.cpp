#include "xmap/model/jsonl.h"

#include <gtest/gtest.h>

#include "test_util.h"
#include "xmap/model/codec.h"

namespace xmap {
namespace {

Result<PatchInput> parse(std::string text) {
  std::string padded = make_padded(std::move(text));
  return parse_patch_jsonl(padded, "in.jsonl", "robot1");
}

std::string error_of(std::string text) {
  auto r = parse(std::move(text));
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Code::invalid);
  return r.status().message();
}

constexpr const char* kA = "11111111-1111-4111-8111-111111111111";
constexpr const char* kB = "22222222-2222-4222-8222-222222222222";

TEST(Jsonl, ReadsNodesDeletesAndTombstones) {
  auto r = parse(fmt::format(
      "{{\"id\":\"{}\",\"t\":3,\"descriptors\":{{\"kind\":\"orb\",\"bytes\":3,\"data\":\"AAEC\"}}}}\n"
      "\n"
      "{{\"delete\":\"{}\"}}\r\n"
      "{{\"tombstone\":\"33333333-3333-4333-8333-333333333333\",\"superseded_by\":\"{}\",\"translation\":[1,2,3]}}",
      kA, kB, kA));
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(r->inserts.size(), 1u);
  EXPECT_EQ(r->inserts[0].line, 1u);
  EXPECT_EQ(r->inserts[0].node.agent, "robot1");
  EXPECT_EQ(r->inserts[0].node.descriptors.count(), 1u);
  ASSERT_EQ(r->deletes.size(), 1u);
  EXPECT_EQ(r->deletes[0].line, 3u);
  ASSERT_EQ(r->tombstones.size(), 1u);
  EXPECT_EQ(r->tombstones[0].line, 4u);
  EXPECT_EQ(r->tombstones[0].tombstone.superseded->pose.translation.z(), 3);
}

TEST(Jsonl, ErrorsNameTheLine) {
  EXPECT_EQ(error_of(fmt::format("{{\"id\":\"{}\"}}\n{{\"id\":", kA)).rfind("in.jsonl:2: malformed JSON", 0), 0u);
  EXPECT_NE(error_of("{\"id\":\"nope\"}").find("in.jsonl:1: bad uuid 'nope'"), std::string::npos);
  EXPECT_NE(error_of(fmt::format("{{\"id\":\"{}\"}}\n{{\"id\":\"{}\"}}", kA, kA)).find("in.jsonl:2: duplicate id"),
            std::string::npos);
  EXPECT_NE(error_of(fmt::format("{{\"id\":\"{}\",\"edges\":[{{\"to\":\"{}\",\"rotation\":[1,1,0,0]}}]}}", kA, kB))
                .find("unit quaternion"),
            std::string::npos);
  EXPECT_NE(error_of(fmt::format("{{\"id\":\"{}\",\"t\":1e999}}", kA)).find("in.jsonl:1:"), std::string::npos);
  EXPECT_NE(error_of(fmt::format("{{\"id\":\"{}\",\"descriptors\":{{\"bytes\":2,\"data\":\"AAEC\"}}}}", kA))
                .find("in.jsonl:1:"),
            std::string::npos);
  EXPECT_NE(error_of(fmt::format("{{\"id\":\"{}\",\"colour\":1}}", kA)).find("unknown field 'colour'"),
            std::string::npos);
  EXPECT_NE(error_of(fmt::format("{{\"id\":\"{}\",\"t\":1,\"t\":2}}", kA)).find("duplicate field 't'"),
            std::string::npos);
  EXPECT_NE(error_of(fmt::format("{{\"id\":\"{}\"}} {{}}", kA)).find("trailing content"), std::string::npos);
  EXPECT_NE(error_of("[1,2]").find("in.jsonl:1:"), std::string::npos);
  EXPECT_NE(error_of(fmt::format("{{\"delete\":\"{}\",\"t\":1}}", kA)).find("only 'delete'"), std::string::npos);
}

TEST(Jsonl, ExportedLinesReadBackToTheSameNode) {
  std::mt19937_64 rng(9);
  Node n = testing::make_node(rng, 5, 2);
  Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Identity() * 0.1;
  c(0, 3) = c(3, 0) = 0.01;
  n.edges[0].covariance = c;
  n.edges[1].pose.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0, 0, 1)));
  n.landmarks = {{1, {0.1f, 0.2f, 0.3f}}, {4, {1e-8f, -2.5f, 3e7f}}};
  n.product = "ST \"ANNES\" ä";
  ASSERT_TRUE(canonicalize(n).ok());
  std::string line;
  node_to_json(n, line);
  auto r = parse(line);
  ASSERT_TRUE(r.ok()) << r.status().message() << "\n" << line;
  EXPECT_EQ(encode(r->inserts[0].node), encode(n));
}

}  // namespace
}  // namespace xmap
