// The sampling policy S (Section V-C of the paper): before a trade, the buyer sends every
// candidate seller a small query made of its most valuable recent nodes, ranked by γ and
// held strictly within the medium's byte budget. Sellers price the sample (their m'_j) and
// answer with tender offers (tender.h). Pure functions of their arguments.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "xmap/model/node.h"
#include "xmap/status.h"

namespace xmap {

struct SampleOptions {
  // The medium's limit for one sample message, headers of the transport included.
  size_t budget_bytes = 64 << 10;
  // Bytes the transport adds around encode_sample()'s output (HTTP headers, framing).
  size_t overhead_bytes = 0;
  // Features kept per node; 0 keeps all.
  uint32_t max_features = 0;
};

struct Sample {
  std::vector<Node> nodes;
  bool operator==(const Sample&) const = default;
};

// Bytes of an empty sample: the magic "XSMP", a version byte and a u32 count.
inline constexpr size_t kSampleHeaderBytes = 9;

// "XSMP", u8 version 1, u32 LE node count, then per node a u32 LE length and the node's
// canonical encoding (encode() of model/codec.h). Nodes are written in the sample's order.
// Each node must be canonical (canonicalize() accepted it); make_sample's are.
std::string encode_sample(const Sample& sample);

// Reads encode_sample()'s format. Strict: invalid naming what is wrong for a bad magic or
// version, a truncated header or node, a node length past the end or over kMaxNodeBlob,
// trailing bytes, a node the codec rejects, more than `max_nodes` nodes, or two nodes with
// the same id.
Result<Sample> decode_sample(std::string_view bytes, size_t max_nodes);

// A copy of `node` fit for a sample: at most `max_features` features (0: all), those with a
// landmark first and then the lowest keypoint indexes, kept in their original order with
// keypoints, descriptors and landmarks consistent and landmark indexes renumbered; no edges
// (a sample is a query, not map data). Id, agent, time, product and quality are kept.
Node downsample(const Node& node, uint32_t max_features);

// The sample of `recent` (values[i] is γ of recent[i], node_value): nodes ranked by value
// descending then id ascending, each down-sampled and added when the encoded sample plus
// overhead_bytes still fits budget_bytes; a node that does not fit is skipped and the next,
// possibly smaller, one tried. So encode_sample(result).size() + overhead_bytes <=
// budget_bytes always. Invalid when even an empty sample does not fit (budget_bytes <
// kSampleHeaderBytes + overhead_bytes), when values and recent differ in size, a value is
// NaN or infinite, two nodes share an id, or a node is not valid (canonicalize()).
Result<Sample> make_sample(std::span<const Node> recent, std::span<const double> values,
                           const SampleOptions& options);

}  // namespace xmap
