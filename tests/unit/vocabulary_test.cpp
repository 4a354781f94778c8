// The place vocabulary and its inverted index, on ORB descriptors of real photographs from
// Debian's visp-images-data (installed by scripts/install-deps.sh).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <set>

#include <opencv2/imgcodecs.hpp>

#include "xmap/vision/features.h"
#include "xmap/vision/vocabulary.h"

namespace xmap::vision {
namespace {

const std::string kVisp = "/usr/share/visp-images-data/ViSP-images/";

struct Image {
  std::string path;
  std::vector<uint8_t> descriptors;
  uint32_t count() const { return static_cast<uint32_t>(descriptors.size() / kDescriptorBytes); }
};

struct Corpus {
  std::string error;  // why the corpus could not be read, if it could not
  std::vector<Image> images;
  std::vector<uint8_t> descriptors;  // all images', back to back
  std::vector<uint32_t> image_of;
};

// Photographs of different scenes and frames of two real camera sequences, 500 ORB features
// each: about 14k descriptors, enough for a k=8, L=3 tree in well under a second.
const Corpus& corpus() {
  static const Corpus c = [] {
    Corpus r;
    std::vector<std::string> files = {"Klimt/Klimt.ppm", "Solvay/Solvay_conference_1927_Version2_1024x705.png",
                                      "mbt-depth/castel/chateau.ppm", "AprilTag/AprilTag.pgm"};
    for (int i = 0; i < 30; i += 3) files.push_back(fmt::format("mbt-depth/castel/castel/image_{:04}.pgm", i));
    for (int i = 0; i < 200; i += 20) files.push_back(fmt::format("mbt/cube/image{:04}.pgm", i));
    FeatureParams fp;
    fp.features = 500;
    for (const std::string& f : files) {
      cv::Mat gray = cv::imread(kVisp + f, cv::IMREAD_GRAYSCALE);
      if (gray.empty()) {
        r.error = "cannot read '" + kVisp + f + "': install visp-images-data (scripts/install-deps.sh)";
        return r;
      }
      Image im{f, extract(gray, fp).descriptors};
      r.descriptors.insert(r.descriptors.end(), im.descriptors.begin(), im.descriptors.end());
      r.image_of.insert(r.image_of.end(), im.count(), static_cast<uint32_t>(r.images.size()));
      r.images.push_back(std::move(im));
    }
    return r;
  }();
  return c;
}

VocabularyParams small_params() {
  VocabularyParams p;
  p.k = 8;
  p.levels = 3;
  p.seed = 7;
  return p;
}

// One trained vocabulary shared by the tests that only read it.
const Vocabulary& trained() {
  static const Vocabulary v = [] {
    const Corpus& c = corpus();
    if (!c.error.empty()) return Vocabulary();
    auto r = Vocabulary::train(c.descriptors, c.image_of, small_params());
    return r.ok() ? std::move(r).value() : Vocabulary();
  }();
  return v;
}

#define REQUIRE_CORPUS()                                       \
  do {                                                         \
    ASSERT_TRUE(corpus().error.empty()) << corpus().error;     \
    ASSERT_FALSE(trained().empty()) << "training failed";      \
  } while (0)

TEST(Vocabulary, TrainingIsDeterministic) {
  REQUIRE_CORPUS();
  const Corpus& c = corpus();
  auto again = Vocabulary::train(c.descriptors, c.image_of, small_params());
  ASSERT_TRUE(again.ok()) << again.status().message();
  EXPECT_EQ(trained().serialize(), again->serialize());
  VocabularyParams other = small_params();
  other.seed = 8;
  auto reseeded = Vocabulary::train(c.descriptors, c.image_of, other);
  ASSERT_TRUE(reseeded.ok());
  EXPECT_NE(trained().serialize(), reseeded->serialize()) << "the seed should change the seeding";
}

TEST(Vocabulary, TreeShape) {
  REQUIRE_CORPUS();
  const Vocabulary& v = trained();
  EXPECT_EQ(v.k(), 8u);
  EXPECT_EQ(v.levels(), 3u);
  // A full tree has 512 leaves; early leaves keep it a little below that.
  EXPECT_GT(v.words(), 300u);
  EXPECT_LE(v.words(), 512u);
}

TEST(Vocabulary, TrainRejectsBadInput) {
  std::vector<uint8_t> d(5 * kDescriptorBytes, 0);
  std::vector<uint32_t> img(5, 0);
  VocabularyParams p;
  auto few = Vocabulary::train(d, img, p);  // 5 < k = 10
  ASSERT_FALSE(few.ok());
  EXPECT_EQ(few.status().code(), Code::invalid);
  EXPECT_NE(few.status().message().find("fewer than k"), std::string::npos) << few.status().message();
  p.k = 2;
  auto mismatch = Vocabulary::train(d, std::span<const uint32_t>(img).first(4), p);
  ASSERT_FALSE(mismatch.ok());
  EXPECT_NE(mismatch.status().message().find("image indexes"), std::string::npos);
  auto ragged = Vocabulary::train(std::span<const uint8_t>(d).first(33), std::span<const uint32_t>(img).first(1), p);
  ASSERT_FALSE(ragged.ok());
  p.k = 1;
  EXPECT_FALSE(Vocabulary::train(d, img, p).ok());
}

// Two tight groups far apart: k=2, one level, must find them, with majority centres.
TEST(Vocabulary, KMajorityFindsSeparatedClusters) {
  std::vector<uint8_t> d;
  std::vector<uint32_t> img;
  for (int i = 0; i < 40; ++i) {
    std::vector<uint8_t> x(kDescriptorBytes, i % 2 ? 0xff : 0x00);
    // Flip one distinct bit in each: the majority of each group is the clean pattern.
    x[size_t(i / 2) % kDescriptorBytes] ^= uint8_t(1u << (i % 8));
    d.insert(d.end(), x.begin(), x.end());
    img.push_back(uint32_t(i));
  }
  VocabularyParams p;
  p.k = 2;
  p.levels = 1;
  auto v = Vocabulary::train(d, img, p);
  ASSERT_TRUE(v.ok()) << v.status().message();
  ASSERT_EQ(v->words(), 2u);
  std::vector<uint8_t> zeros(kDescriptorBytes, 0x00), ones(kDescriptorBytes, 0xff);
  WordId a = v->quantise(zeros.data(), 0, nullptr), b = v->quantise(ones.data(), 0, nullptr);
  EXPECT_NE(a, b);
  // Every training descriptor falls with its own group.
  for (int i = 0; i < 40; ++i) EXPECT_EQ(v->quantise(&d[size_t(i) * kDescriptorBytes], 0, nullptr), i % 2 ? b : a);
  // 20 of 40 images hold each word: idf = log 2, so a one-word image is weighted 1.
  BowVector bow;
  v->transform(zeros, &bow, nullptr, 0);
  ASSERT_EQ(bow.words.size(), 1u);
  EXPECT_FLOAT_EQ(bow.words[0].second, 1.0f);
}

TEST(Vocabulary, ParseRoundTrip) {
  REQUIRE_CORPUS();
  std::string bytes = trained().serialize();
  EXPECT_EQ(bytes.substr(0, 18), "xmap-vocabulary 1\n");
  auto v = Vocabulary::parse(bytes);
  ASSERT_TRUE(v.ok()) << v.status().message();
  EXPECT_EQ(v->serialize(), bytes);
  EXPECT_EQ(v->words(), trained().words());
  const Image& im = corpus().images[0];
  BowVector a, b;
  FeatureVector fa, fb;
  trained().transform(im.descriptors, &a, &fa, 1);
  v->transform(im.descriptors, &b, &fb, 1);
  EXPECT_EQ(a, b);
  EXPECT_EQ(fa, fb);
}

// Offsets into the serialised form: the header's two lines, then 48-byte node records
// (descriptor, first child, children, word, idf).
struct Layout {
  size_t body;
  size_t record(uint32_t node, size_t field) const { return body + size_t(node) * 48 + field; }
};
constexpr size_t kFirstChild = 32, kChildren = 36, kWord = 40, kIdf = 44;

Layout layout_of(const std::string& bytes) { return {bytes.find('\n', 18) + 1}; }

void put32(std::string* s, size_t at, uint32_t v) {
  for (int b = 0; b < 4; ++b) (*s)[at + size_t(b)] = static_cast<char>((v >> (8 * b)) & 0xff);
}
uint32_t get32(const std::string& s, size_t at) {
  uint32_t v = 0;
  for (int b = 3; b >= 0; --b) v = (v << 8) | static_cast<uint8_t>(s[at + size_t(b)]);
  return v;
}

void expect_invalid(const std::string& bytes, const std::string& what, const char* label) {
  auto r = Vocabulary::parse(bytes);
  ASSERT_FALSE(r.ok()) << label << ": accepted";
  EXPECT_EQ(r.status().code(), Code::invalid) << label;
  EXPECT_NE(r.status().message().find(what), std::string::npos)
      << label << ": '" << r.status().message() << "' does not say '" << what << "'";
}

TEST(Vocabulary, ParseRejectsCorruptInput) {
  REQUIRE_CORPUS();
  const std::string good = trained().serialize();
  const Layout l = layout_of(good);
  // The first two leaves, and the first and last inner nodes below the root.
  uint32_t leaf = 0, leaf2 = 0, inner = 0, last_inner = 0;
  for (uint32_t i = 1; l.record(i, 48) <= good.size(); ++i) {
    if (get32(good, l.record(i, kChildren)) != 0) {
      if (!inner) inner = i;
      last_inner = i;
    } else if (!leaf) {
      leaf = i;
    } else if (!leaf2) {
      leaf2 = i;
    }
  }
  ASSERT_NE(leaf, 0u);
  ASSERT_NE(leaf2, 0u);
  ASSERT_NE(inner, 0u);

  expect_invalid("", "not an xmap vocabulary", "empty");
  expect_invalid("P5\n640 480\n255\n", "not an xmap vocabulary", "wrong magic");
  expect_invalid("xmap-vocabulary 2\n" + good.substr(18), "unsupported version", "version 2");
  expect_invalid(good.substr(0, 18), "truncated header", "header only");
  expect_invalid(good.substr(0, good.find(" nodes=")) + "\n" + good.substr(l.body), "malformed header",
                 "header without nodes=");
  expect_invalid(good.substr(0, l.body + 100), "truncated", "cut in the records");
  expect_invalid(good.substr(0, good.size() - 1), "truncated", "last byte missing");
  expect_invalid(good + "x", "trailing data", "one byte too many");

  std::string s = good;
  s.replace(18, 4, "k=1 ");
  expect_invalid(s, "below 2", "k=1");
  s = good;
  s.insert(20, "0");  // k=08
  expect_invalid(s, "malformed header", "leading zero");
  {
    // nodes= larger than the input: must be refused before anything is allocated for it.
    std::string h = fmt::format("xmap-vocabulary 1\nk=8 levels=3 words=1 nodes=4294967295\n");
    expect_invalid(h + good.substr(l.body), "truncated", "huge node count");
  }
  s = good;
  put32(&s, l.record(0, kFirstChild), 2);
  expect_invalid(s, "expected 1", "root's children misplaced");
  s = good;
  put32(&s, l.record(0, kChildren), 9);
  expect_invalid(s, "more than k", "too many children");
  s = good;
  put32(&s, l.record(inner, kFirstChild), 0xfffffff0u);
  expect_invalid(s, "children start at", "child range outside the array");
  s = good;
  put32(&s, l.record(leaf, kWord), trained().words());
  expect_invalid(s, "outside", "word out of range");
  s = good;
  put32(&s, l.record(leaf, kWord), get32(good, l.record(leaf2, kWord)));
  expect_invalid(s, "appears at nodes", "word twice");
  if (get32(good, l.record(last_inner, kChildren)) < trained().k()) {
    s = good;
    put32(&s, l.record(last_inner, kChildren), get32(good, l.record(last_inner, kChildren)) + 1);
    expect_invalid(s, "run past", "last children past the array");
  }
  s = good;
  put32(&s, l.record(leaf, kIdf), 0x7fc00000u);  // NaN
  expect_invalid(s, "idf", "NaN idf");
  s = good;
  put32(&s, l.record(leaf, kIdf), 0xbf800000u);  // -1
  expect_invalid(s, "idf", "negative idf");
  s = good;
  put32(&s, l.record(inner, kIdf), 0x3f800000u);
  expect_invalid(s, "inner node", "idf on an inner node");
  s = good;
  s[l.record(0, 5)] = 1;
  expect_invalid(s, "root node has a descriptor", "root descriptor");
  s = good;
  s.replace(s.find("levels=3"), 8, "levels=1");
  expect_invalid(s, "levels=1", "deeper than levels");
}

TEST(Vocabulary, TransformProperties) {
  REQUIRE_CORPUS();
  const Vocabulary& v = trained();
  for (const Image& im : corpus().images) {
    BowVector bow;
    FeatureVector fv;
    v.transform(im.descriptors, &bow, &fv, 1);
    ASSERT_FALSE(bow.words.empty()) << im.path;
    double l1 = 0;
    for (size_t i = 0; i < bow.words.size(); ++i) {
      EXPECT_GT(bow.words[i].second, 0.0f);
      EXPECT_LT(bow.words[i].first, v.words());
      if (i) {
        EXPECT_LT(bow.words[i - 1].first, bow.words[i].first);
      }
      l1 += bow.words[i].second;
    }
    EXPECT_NEAR(l1, 1.0, 1e-5) << im.path;
    // The direct index covers every feature once, in increasing order within each node.
    std::set<uint32_t> seen;
    for (size_t i = 0; i < fv.nodes.size(); ++i) {
      if (i) {
        EXPECT_LT(fv.nodes[i - 1].first, fv.nodes[i].first);
      }
      for (size_t j = 0; j < fv.nodes[i].second.size(); ++j) {
        if (j) {
          EXPECT_LT(fv.nodes[i].second[j - 1], fv.nodes[i].second[j]);
        }
        EXPECT_TRUE(seen.insert(fv.nodes[i].second[j]).second);
        TreeNodeId node = 0;
        v.quantise(&im.descriptors[size_t(fv.nodes[i].second[j]) * kDescriptorBytes], 1, &node);
        EXPECT_EQ(node, fv.nodes[i].first);
      }
    }
    EXPECT_EQ(seen.size(), im.count());
    EXPECT_FLOAT_EQ(Vocabulary::score(bow, bow), 1.0f) << im.path;
  }
  // With levels_up >= levels every feature sits under the root.
  FeatureVector root;
  v.transform(corpus().images[0].descriptors, nullptr, &root, v.levels());
  ASSERT_EQ(root.nodes.size(), 1u);
  EXPECT_EQ(root.nodes[0].first, 0u);
  EXPECT_EQ(root.nodes[0].second.size(), corpus().images[0].count());
}

TEST(Vocabulary, ScoreIsSymmetricAndBounded) {
  REQUIRE_CORPUS();
  std::vector<BowVector> bows;
  for (const Image& im : corpus().images) {
    bows.emplace_back();
    trained().transform(im.descriptors, &bows.back(), nullptr, 0);
  }
  for (size_t i = 0; i < bows.size(); ++i)
    for (size_t j = 0; j < bows.size(); ++j) {
      float s = Vocabulary::score(bows[i], bows[j]);
      EXPECT_EQ(s, Vocabulary::score(bows[j], bows[i]));
      EXPECT_GE(s, 0.0f);
      EXPECT_LE(s, 1.0f);
      if (i != j) {
        EXPECT_LT(s, 0.99f) << corpus().images[i].path << " vs " << corpus().images[j].path;
      }
    }
  EXPECT_EQ(Vocabulary::score(bows[0], BowVector{}), 0.0f);
}

TEST(Database, QueryFindsItselfFirst) {
  REQUIRE_CORPUS();
  const Vocabulary& v = trained();
  Database db(v.words());
  std::vector<BowVector> bows;
  for (const Image& im : corpus().images) {
    bows.emplace_back();
    v.transform(im.descriptors, &bows.back(), nullptr, 0);
    EXPECT_EQ(db.add(bows.back()), bows.size() - 1);
  }
  ASSERT_EQ(db.size(), bows.size());
  for (size_t q = 0; q < bows.size(); ++q) {
    auto hits = db.query(bows[q], 0, 0.0f);
    ASSERT_FALSE(hits.empty());
    EXPECT_EQ(hits[0].entry, q) << corpus().images[q].path;
    EXPECT_NEAR(hits[0].score, 1.0f, 1e-5);
    for (size_t i = 0; i < hits.size(); ++i) {
      // The same float Vocabulary::score gives, from the postings alone.
      EXPECT_EQ(hits[i].score, Vocabulary::score(bows[q], bows[hits[i].entry]));
      if (i) {
        EXPECT_TRUE(hits[i - 1].score > hits[i].score ||
                    (hits[i - 1].score == hits[i].score && hits[i - 1].entry < hits[i].entry));
      }
    }
    auto top3 = db.query(bows[q], 3, 0.0f);
    ASSERT_EQ(top3.size(), std::min<size_t>(3, hits.size()));
    EXPECT_TRUE(std::equal(top3.begin(), top3.end(), hits.begin()));
    float cut = hits.size() > 1 ? hits[1].score : 0.5f;
    for (const auto& h : db.query(bows[q], 0, cut)) EXPECT_GE(h.score, cut);
  }
  EXPECT_TRUE(db.query(BowVector{}, 0, 0.0f).empty());
}

// The other sequence frame of the castle is its nearest neighbour among the photographs.
TEST(Database, NeighbouringFramesScoreHigherThanOtherScenes) {
  REQUIRE_CORPUS();
  const Vocabulary& v = trained();
  cv::Mat gray = cv::imread(kVisp + "mbt-depth/castel/castel/image_0001.pgm", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(gray.empty()) << "cannot read castel/image_0001.pgm: install visp-images-data";
  FeatureParams fp;
  fp.features = 500;
  Features f = extract(gray, fp);
  BowVector q;
  auto t0 = std::chrono::steady_clock::now();
  v.transform(f.descriptors, &q, nullptr, 0);
  auto t1 = std::chrono::steady_clock::now();
  Database db(v.words());
  for (const Image& im : corpus().images) {
    BowVector b;
    v.transform(im.descriptors, &b, nullptr, 0);
    db.add(b);
  }
  auto hits = db.query(q, 1, 0.0f);
  ASSERT_EQ(hits.size(), 1u);
  EXPECT_EQ(corpus().images[hits[0].entry].path, "mbt-depth/castel/castel/image_0000.pgm");
  std::cout << "transform of " << f.count() << " descriptors: "
            << std::chrono::duration<double, std::micro>(t1 - t0).count() << " us\n";
}

}  // namespace
}  // namespace xmap::vision
