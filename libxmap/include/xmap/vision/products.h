// A product policy for robots without street labels or GPS (Section VI-A: "clusters of visual
// words which are common to certain scenes"): a node's product is the branch of the place
// vocabulary's tree, `level` levels below the root, under which most of its features fall.
// Every robot of a fleet holds the same vocabulary, so all place a node alike.
#pragma once

#include <memory>

#include "xmap/market/catalogue.h"
#include "xmap/vision/vocabulary.h"

namespace xmap::vision {

// Products "words/L/N": N the breadth-first id of the tree node at `level` (1 = the root's
// children) holding most of the node's descriptors, ties to the smaller id; nullopt for a node
// without 32-byte descriptors. Adjacency: none (a cluster of words has no neighbours on a map
// by itself; WINDOW then buys just the current product).
std::unique_ptr<ProductPolicy> make_words_policy(std::shared_ptr<const Vocabulary> vocab, uint32_t level);

}  // namespace xmap::vision
