// A binary bag-of-words place vocabulary in the manner of DBoW2 (Gálvez-López and Tardós,
// 2012): "DBoW2-style tf-idf". A tree of k-majority clusters of 256-bit descriptors, L levels
// deep; its leaves are the words, weighted by inverse document frequency. An image becomes a
// sparse tf-idf vector (BowVector) and, for one level of the tree, a direct index of which of
// its features fall under each tree node (FeatureVector), so descriptor matching between two
// images compares only features under the same node. Not FAB-MAP.
//
// Everything here is deterministic: training from the same descriptors and seed gives the same
// bytes on every machine, so a fleet can name its vocabulary by the git oid of those bytes.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "xmap/status.h"

namespace xmap::vision {

using WordId = uint32_t;
using TreeNodeId = uint32_t;  // 0 is the root; nodes are numbered breadth first

inline constexpr uint32_t kDescriptorBytes = 32;  // ORB, 256 bits

// tf-idf weights of one image, by word strictly increasing, L1-normalised (sum of |w| = 1).
struct BowVector {
  std::vector<std::pair<WordId, float>> words;
  bool operator==(const BowVector&) const = default;
};

// Direct index: for each tree node at the chosen level (strictly increasing), the indexes of
// the image's features whose path through the tree passes it (increasing).
struct FeatureVector {
  std::vector<std::pair<TreeNodeId, std::vector<uint32_t>>> nodes;
  bool operator==(const FeatureVector&) const = default;
};

struct VocabularyParams {
  uint32_t k = 10;       // branching factor
  uint32_t levels = 4;   // depth: up to k^levels words
  uint32_t seed = 1;     // k-means++ seeding
  uint32_t iterations = 8;  // k-majority refinement rounds per tree node at most
};

class Vocabulary {
 public:
  Vocabulary() = default;

  // Trains from `count` descriptors of kDescriptorBytes each, back to back, each one
  // image feature; `image_of[i]` says which training image descriptor i came from, for the
  // idf (log of images / images containing the word). Code::invalid when there are fewer
  // descriptors than k or the sizes disagree.
  static Result<Vocabulary> train(std::span<const uint8_t> descriptors, std::span<const uint32_t> image_of,
                                  const VocabularyParams& params);

  // The file format (xmap-vocabulary(5)): a header line, then the tree in a fixed binary
  // layout. parse() validates everything (Code::invalid names what is wrong) and never trusts
  // a size it has not checked against the input.
  static Result<Vocabulary> parse(std::string_view bytes);
  std::string serialize() const;

  bool empty() const { return words_ == 0; }
  uint32_t words() const { return words_; }
  uint32_t k() const { return k_; }
  uint32_t levels() const { return levels_; }

  // The word of one descriptor, and the tree node it passes at `level` (0 = root's children
  // level is 1; level counts from the leaves upwards as DBoW2's `levelsup`).
  WordId quantise(const uint8_t* descriptor, uint32_t levels_up, TreeNodeId* node) const;

  // The image's BowVector and, with `direct`, its FeatureVector at `levels_up` above the
  // leaves. `descriptors` holds count * kDescriptorBytes bytes.
  void transform(std::span<const uint8_t> descriptors, BowVector* bow, FeatureVector* direct,
                 uint32_t levels_up) const;

  // DBoW2's L1 score in [0, 1]: 1 - 0.5 * |a - b|_1 over L1-normalised vectors.
  static float score(const BowVector& a, const BowVector& b);

 private:
  // Implementation's choice of layout (one flat array of nodes is expected).
  uint32_t k_ = 0, levels_ = 0, words_ = 0;
  struct TreeNode {
    uint8_t descriptor[kDescriptorBytes];
    uint32_t first_child = 0;  // 0 for a leaf
    uint32_t children = 0;
    WordId word = 0;           // leaves only
    float idf = 0;             // leaves only
  };
  std::vector<TreeNode> nodes_;
  std::vector<TreeNodeId> word_node_;  // word -> its leaf
  friend class VocabularyBuilder;
};

// The inverted index: which entries (map nodes) hold each word. Queries cost in proportion to
// the entries sharing words with the query, not to the size of the map.
class Database {
 public:
  explicit Database(uint32_t words = 0) : inverted_(words) {}
  // Adds an entry; returns its index (0, 1, 2, ... in order of adding).
  uint32_t add(const BowVector& bow);
  size_t size() const { return entries_; }

  struct Hit {
    uint32_t entry;
    float score;  // Vocabulary::score of the query and the entry
    bool operator==(const Hit&) const = default;
  };
  // Entries scoring at least `min_score` with `bow`, best first (ties by entry), at most
  // `max_results` of them (0 = no limit). Only entries sharing a word with `bow` are scored, so
  // an entry of score 0 is never returned, whatever `min_score`.
  std::vector<Hit> query(const BowVector& bow, size_t max_results, float min_score) const;

 private:
  std::vector<std::vector<std::pair<uint32_t, float>>> inverted_;  // word -> (entry, weight)
  size_t entries_ = 0;
};

}  // namespace xmap::vision
