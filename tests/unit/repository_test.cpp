#include "xmap/storage/repository.h"

#include <gtest/gtest.h>

#include <set>

#include "test_util.h"
#include "xmap/merge/diff.h"
#include "xmap/merge/fsck.h"
#include "xmap/merge/revert.h"
#include "xmap/model/codec.h"
#include "xmap/storage/document.h"
#include "xmap/storage/patch.h"

namespace xmap {
namespace {

PatchOptions opts(int64_t t = 1000) {
  PatchOptions o;
  o.agent = "robot1";
  o.time = t;
  return o;
}

Repository make_repo(const std::string& path, int fanout = 2) {
  InitOptions io;
  io.format.fanout = fanout;
  auto r = Repository::init(path, io);
  EXPECT_TRUE(r.ok()) << r.status().message();
  return std::move(r).value();
}

Oid head_state(const Repository& repo) { return repo.read_commit(*repo.head())->tree; }

// The live node set of a state, by a full walk: the reference the O(change) code is checked against.
std::set<Uuid> live_set(const Repository& repo, const Oid& state) {
  std::set<Uuid> out;
  EXPECT_TRUE(repo.for_each(state, EntryKind::node, [&](const Uuid& id, const Oid&) {
                    out.insert(id);
                    return Status::Ok();
                  }).ok());
  return out;
}

TEST(Repository, RootCommitIsCanonical) {
  testing::TempDir a, b;
  Repository ra = make_repo(a.path() + "/r");
  Repository rb = make_repo(b.path() + "/r");
  EXPECT_EQ(*ra.head(), *rb.head());
  Repository rc = make_repo(b.path() + "/other", 1);
  EXPECT_NE(*rc.head(), *ra.head());  // the format is part of the state
  EXPECT_EQ(Repository::init(a.path() + "/r", {}).status().code(), Code::conflict);
}

TEST(Repository, OpenRefusesWhatIsNotAnXmapRepository) {
  testing::TempDir d;
  EXPECT_EQ(Repository::open(d.path()).status().code(), Code::not_repository);
}

TEST(Repository, RecordsAndReadsBack) {
  testing::TempDir d;
  Repository repo = make_repo(d.path() + "/r");
  std::mt19937_64 rng(11);
  PatchInput p;
  Node a = testing::make_node(rng, 4, 0), b = testing::make_node(rng, 4, 0);
  b.edges.push_back(Edge{a.id, EdgeKind::odometry, {}, std::nullopt});
  ASSERT_TRUE(canonicalize(a).ok());
  ASSERT_TRUE(canonicalize(b).ok());
  p.inserts = {{b, 1}, {a, 2}};  // order within a patch does not matter
  auto r = record_patch(repo, p, "in", opts());
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->inserted, 2u);
  EXPECT_EQ(r->commit.trailer("Xmap-Inserted"), "2");
  auto blob = repo.entry(r->commit.tree, EntryKind::node, b.id);
  ASSERT_TRUE(blob.ok() && blob->has_value());
  EXPECT_EQ(*repo.read_node(**blob), b);
  auto s = repo.summary(r->commit.tree);
  EXPECT_EQ(s->nodes, 2u);
  EXPECT_EQ(s->edges, 1u);
  auto f = fsck_state(repo, r->commit.tree);
  ASSERT_TRUE(f.ok());
  EXPECT_TRUE(f->ok()) << f->problems[0].id << " " << f->problems[0].message;
  EXPECT_EQ(f->components, 1u);
}

TEST(Repository, RefusalsWriteNothing) {
  testing::TempDir d;
  Repository repo = make_repo(d.path() + "/r");
  std::mt19937_64 rng(12);
  Oid before = *repo.head();
  Node a = testing::make_node(rng, 2, 1);  // its edge points nowhere
  ASSERT_TRUE(canonicalize(a).ok());
  PatchInput p;
  p.inserts = {{a, 7}};
  auto r = record_patch(repo, p, "in", opts());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), Code::invalid);
  EXPECT_NE(r.status().message().find("in:7: "), std::string::npos);
  EXPECT_NE(r.status().message().find("edge to missing node"), std::string::npos);
  EXPECT_EQ(*repo.head(), before);
  EXPECT_TRUE(std::filesystem::is_empty(repo.git_dir() + "objects/pack") ||
              std::distance(std::filesystem::directory_iterator(repo.git_dir() + "objects/pack"),
                            std::filesystem::directory_iterator()) == 2);  // the root's pack only
  PatchInput del;
  del.deletes = {{Uuid::random(rng), 1}};
  EXPECT_EQ(record_patch(repo, del, "in", opts()).status().code(), Code::invalid);
  EXPECT_EQ(record_patch(repo, PatchInput{}, "in", opts()).status().code(), Code::invalid);
}

TEST(Repository, SameNodesGiveTheSameStateOnEveryRobot) {
  testing::TempDir d;
  Repository r1 = make_repo(d.path() + "/r1"), r2 = make_repo(d.path() + "/r2");
  std::mt19937_64 rng(13);
  std::vector<Node> nodes;
  for (int i = 0; i < 50; ++i) {
    nodes.push_back(testing::make_node(rng, 3, 0));
    ASSERT_TRUE(canonicalize(nodes.back()).ok());
  }
  PatchInput all, first, second;
  for (size_t i = 0; i < nodes.size(); ++i) {
    all.inserts.push_back({nodes[i], i + 1});
    (i % 2 ? first : second).inserts.push_back({nodes[i], i + 1});
  }
  ASSERT_TRUE(record_patch(r1, all, "in", opts(1)).ok());
  ASSERT_TRUE(record_patch(r2, first, "in", opts(2)).ok());
  ASSERT_TRUE(record_patch(r2, second, "in", opts(3)).ok());
  EXPECT_EQ(head_state(r1), head_state(r2));
  EXPECT_NE(*r1.head(), *r2.head());  // different histories, one state
}

// Random sequences of inserts, deletes and reverts: the summary kept incrementally always
// equals fsck's recount, and the O(change) diff equals the set difference of full walks.
TEST(Repository, RandomHistoriesKeepSummaryAndDiffExact) {
  for (int fanout : {0, 1, 2}) {
    testing::TempDir d;
    Repository repo = make_repo(d.path() + "/r", fanout);
    std::mt19937_64 rng(100 + uint64_t(fanout));
    std::vector<Uuid> live;
    std::vector<Oid> commits{*repo.head()};
    for (int step = 0; step < 25; ++step) {
      PatchInput p;
      size_t line = 0;
      int action = int(rng() % 5);
      if (action == 4 && commits.size() > 1) {
        auto r = revert_patch(repo, commits.back(), opts(step));
        if (r.ok()) commits.push_back(r->commit.id);
        else EXPECT_EQ(r.status().code(), Code::invalid) << r.status().message();
      } else {
        std::set<Uuid> gone;
        if (action >= 2 && !live.empty()) {
          for (int k = 0; k < 3 && !live.empty(); ++k) {
            size_t i = rng() % live.size();
            if (gone.insert(live[i]).second) p.deletes.push_back({live[i], ++line});
          }
        }
        for (int k = int(rng() % 6); k >= 0; --k) {
          Node n = testing::make_node(rng, 2, 0);
          if (!live.empty() && rng() % 2) {
            Uuid to = live[rng() % live.size()];
            n.edges.push_back(Edge{to, EdgeKind::odometry, {}, std::nullopt});
          }
          ASSERT_TRUE(canonicalize(n).ok());
          p.inserts.push_back({n, ++line});
        }
        auto r = record_patch(repo, p, "in", opts(step));
        ASSERT_TRUE(r.ok()) << r.status().message();
        commits.push_back(r->commit.id);
      }
      Oid now = head_state(repo);
      std::set<Uuid> now_live = live_set(repo, now);
      live.assign(now_live.begin(), now_live.end());
      auto report = fsck_state(repo, now);
      ASSERT_TRUE(report.ok());
      for (const auto& pr : report->problems) ADD_FAILURE() << pr.id << " " << pr.object << ": " << pr.message;
      // Diff against every earlier state.
      for (const Oid& c : commits) {
        Oid then = repo.read_commit(c)->tree;
        auto diff = diff_states(repo, then, now);
        ASSERT_TRUE(diff.ok());
        std::set<Uuid> a = live_set(repo, then), b = live_set(repo, now), ins, del;
        std::set_difference(b.begin(), b.end(), a.begin(), a.end(), std::inserter(ins, ins.end()));
        std::set_difference(a.begin(), a.end(), b.begin(), b.end(), std::inserter(del, del.end()));
        EXPECT_EQ(std::set<Uuid>(diff->inserted.begin(), diff->inserted.end()), ins);
        EXPECT_EQ(std::set<Uuid>(diff->deleted.begin(), diff->deleted.end()), del);
      }
    }
  }
}

TEST(Repository, RevertDeletesWhatThePatchInserted) {
  testing::TempDir d;
  Repository repo = make_repo(d.path() + "/r");
  std::mt19937_64 rng(14);
  Node a = testing::make_node(rng, 2, 0), b = testing::make_node(rng, 2, 0);
  b.edges.push_back(Edge{a.id, EdgeKind::odometry, {}, std::nullopt});
  ASSERT_TRUE(canonicalize(a).ok());
  ASSERT_TRUE(canonicalize(b).ok());
  PatchInput pa, pb;
  pa.inserts = {{a, 1}};
  pb.inserts = {{b, 1}};
  Oid before = head_state(repo);
  auto ra = record_patch(repo, pa, "in", opts());
  ASSERT_TRUE(ra.ok());
  ASSERT_TRUE(record_patch(repo, pb, "in", opts()).ok());
  // b's edge into a resolves through a's tombstone: the revert needs no later patch undone.
  auto inv = revert_patch(repo, ra->commit.id, opts());
  ASSERT_TRUE(inv.ok()) << inv.status().message();
  EXPECT_EQ(inv->deleted, 1u);
  EXPECT_EQ(live_set(repo, head_state(repo)), std::set<Uuid>{b.id});
  EXPECT_TRUE(fsck_state(repo, head_state(repo))->ok());
  EXPECT_EQ(diff_states(repo, before, head_state(repo))->inserted, std::vector<Uuid>{b.id});
  // Nothing left to revert, a deletion cannot be inverted, and neither can the root.
  EXPECT_EQ(revert_patch(repo, ra->commit.id, opts()).status().code(), Code::invalid);
  EXPECT_EQ(revert_patch(repo, inv->commit.id, opts()).status().code(), Code::invalid);
  EXPECT_EQ(revert_patch(repo, *repo.resolve("HEAD~3"), opts()).status().code(), Code::invalid);
}

TEST(Repository, DeletedNodesNeverComeBack) {
  testing::TempDir d;
  Repository repo = make_repo(d.path() + "/r");
  std::mt19937_64 rng(16);
  Node a = testing::make_node(rng, 2, 0);
  ASSERT_TRUE(canonicalize(a).ok());
  PatchInput p, del;
  p.inserts = {{a, 1}};
  del.deletes = {{a.id, 1}};
  ASSERT_TRUE(record_patch(repo, p, "in", opts()).ok());
  ASSERT_TRUE(record_patch(repo, del, "in", opts()).ok());
  auto again = record_patch(repo, p, "in", opts());
  EXPECT_EQ(again.status().code(), Code::invalid);
  EXPECT_NE(again.status().message().find("was deleted"), std::string::npos);
  EXPECT_EQ(repo.summary(head_state(repo))->tombstones, 1u);
}

TEST(Repository, CompareAndSwapRefusesAStaleHead) {
  testing::TempDir d;
  Repository repo = make_repo(d.path() + "/r");
  Oid root = *repo.head();
  Oid bogus = root;
  bogus.bytes[0] ^= 1;
  EXPECT_EQ(repo.update_head(bogus, root, "test").code(), Code::not_fast_forward);
}


// A document under a ref: versions chain as commits, a stale writer is refused, the map's
// branch is untouched.
TEST(Document, WritesChainAndRefuseStaleWriters) {
  testing::TempDir d;
  auto repo = Repository::init(d.path() + "/r", InitOptions{Format{}, {}, ""});
  ASSERT_TRUE(repo.ok());
  const std::string ref = "refs/xmap/market/ledger";
  Signature who{"robot1", "robot1@xmap", 1700000000, 0};
  auto none = read_document(*repo, ref, "ledger.json");
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->commit);
  EXPECT_EQ(none->text, "");
  Oid head = *repo->head();
  auto first = write_document(*repo, ref, "ledger.json", "{\"v\":1}\n", std::nullopt, who, "ledger");
  ASSERT_TRUE(first.ok()) << first.status().message();
  auto second = write_document(*repo, ref, "ledger.json", "{\"v\":2}\n", *first, who, "ledger");
  ASSERT_TRUE(second.ok());
  auto read = read_document(*repo, ref, "ledger.json");
  ASSERT_TRUE(read.ok());
  EXPECT_EQ(read->text, "{\"v\":2}\n");
  EXPECT_EQ(read->commit, *second);
  EXPECT_EQ(repo->read_commit(*second)->parents, std::vector<Oid>{*first});
  // A writer that read the first version loses the race.
  auto stale = write_document(*repo, ref, "ledger.json", "{\"v\":3}\n", *first, who, "ledger");
  EXPECT_EQ(stale.status().code(), Code::not_fast_forward);
  auto fresh = write_document(*repo, "refs/xmap/other", "x", "y", *first, who, "x");
  EXPECT_EQ(fresh.status().code(), Code::not_fast_forward);  // expected a ref that does not exist
  EXPECT_EQ(*repo->head(), head);
  EXPECT_EQ(read_document(*repo, ref, "other.json").status().code(), Code::corruption);
}

}  // namespace
}  // namespace xmap
