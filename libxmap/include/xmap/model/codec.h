// The canonical binary encoding of nodes and tombstones (xmap-format(5)). The same node always
// encodes to the same bytes, so the same blob oid on every robot; decoding rejects anything the
// encoder would not write.
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "xmap/model/node.h"
#include "xmap/status.h"

namespace xmap {

inline constexpr size_t kMaxNodeBlob = 64u << 20;
inline constexpr size_t kMaxAgentName = 64;
inline constexpr size_t kMaxProduct = 256;
inline constexpr size_t kMaxQuality = 64;
inline constexpr size_t kMaxQualityKey = 32;
inline constexpr size_t kMaxDescriptorKind = 16;
inline constexpr uint32_t kMaxDescriptorSize = 1024;
inline constexpr double kUnitTolerance = 1e-6;

bool valid_agent_name(std::string_view s);

// Checks every rule of the format and brings the node to canonical form: edges sorted by
// (to, kind), quaternion signs canonical, negative zeros made positive. Invalid on a NaN or
// infinite real, a non-unit rotation, an asymmetric covariance, a duplicate or self edge, sizes
// that disagree, or a bad name. The message names the field.
Status canonicalize(Node& node);
Status canonicalize(Tombstone& t);
Status canonicalize(MatchList& m);
Status canonicalize(PathMemory& m);
Status canonicalize_pose(Pose& pose);
// The inverse transform, canonical.
Pose inverse(const Pose& p);
// a * b: p_x = a * (b * p_y).
Pose compose(const Pose& a, const Pose& b);

// Encodes a node that canonicalize() accepted (asserts in debug builds otherwise).
std::string encode(const Node& node);
std::string encode(const Tombstone& t);
std::string encode(const MatchList& m);
std::string encode(const PathMemory& m);
// Appends to `out` instead; for hot paths that reuse one buffer.
void encode_to(const Node& node, std::string& out);

// Decodes and checks canonical form. Corruption on any violation, naming the field.
Result<Node> decode_node(std::span<const uint8_t> bytes);
Result<Tombstone> decode_tombstone(std::span<const uint8_t> bytes);
Result<MatchList> decode_matches(std::span<const uint8_t> bytes);
Result<PathMemory> decode_memory(std::span<const uint8_t> bytes);

}  // namespace xmap
