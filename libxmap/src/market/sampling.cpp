#include "xmap/market/sampling.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <numeric>
#include <set>

#include "xmap/model/codec.h"

namespace xmap {
namespace {

constexpr char kMagic[4] = {'X', 'S', 'M', 'P'};
constexpr uint8_t kVersion = 1;

void put_u32(std::string& out, uint32_t v) {
  static_assert(std::endian::native == std::endian::little);
  char b[4];
  std::memcpy(b, &v, 4);
  out.append(b, 4);
}

uint32_t get_u32(std::string_view in, size_t pos) {
  uint32_t v;
  std::memcpy(&v, in.data() + pos, 4);
  return v;
}

}  // namespace

std::string encode_sample(const Sample& sample) {
  std::string out(kMagic, 4);
  out.push_back(static_cast<char>(kVersion));
  put_u32(out, static_cast<uint32_t>(sample.nodes.size()));
  std::string blob;
  for (const Node& n : sample.nodes) {
    blob.clear();
    encode_to(n, blob);
    put_u32(out, static_cast<uint32_t>(blob.size()));
    out += blob;
  }
  return out;
}

Result<Sample> decode_sample(std::string_view in, size_t max_nodes) {
  if (in.size() < kSampleHeaderBytes) return Error(Code::invalid, "sample: truncated header ({} bytes)", in.size());
  if (std::memcmp(in.data(), kMagic, 4) != 0) return Error(Code::invalid, "sample: bad magic");
  if (static_cast<uint8_t>(in[4]) != kVersion)
    return Error(Code::invalid, "sample: unknown version {}", static_cast<unsigned>(static_cast<uint8_t>(in[4])));
  const uint32_t count = get_u32(in, 5);
  if (count > max_nodes) return Error(Code::invalid, "sample: {} nodes, more than the limit {}", count, max_nodes);
  Sample s;
  // Each node takes at least its 4-byte length: a hostile count cannot make us reserve more.
  s.nodes.reserve(std::min<size_t>(count, (in.size() - kSampleHeaderBytes) / 4));
  std::set<Uuid> seen;
  size_t pos = kSampleHeaderBytes;
  for (uint32_t i = 0; i < count; ++i) {
    if (in.size() - pos < 4) return Error(Code::invalid, "sample: truncated at the length of node {}", i);
    const uint32_t len = get_u32(in, pos);
    pos += 4;
    if (len > kMaxNodeBlob) return Error(Code::invalid, "sample: node {} of {} bytes exceeds the limit", i, len);
    if (in.size() - pos < len) return Error(Code::invalid, "sample: node {} length {} runs past the end", i, len);
    auto node = decode_node(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(in.data() + pos), len));
    if (!node) return Error(Code::invalid, "sample: node {}: {}", i, node.status().message());
    pos += len;
    if (!seen.insert(node->id).second)
      return Error(Code::invalid, "sample: node {} repeats id {}", i, node->id.to_string());
    s.nodes.push_back(std::move(node).value());
  }
  if (pos != in.size()) return Error(Code::invalid, "sample: {} trailing bytes", in.size() - pos);
  return s;
}

Node downsample(const Node& node, uint32_t max_features) {
  Node out;
  out.id = node.id;
  out.agent = node.agent;
  out.time = node.time;
  out.product = node.product;
  out.quality = node.quality;
  const uint32_t n = node.descriptors.count();
  if (max_features == 0 || n <= max_features) {
    out.descriptors = node.descriptors;
    out.keypoints = node.keypoints;
    out.landmarks = node.landmarks;
    return out;
  }
  // Features with a 3D landmark are the ones a seller can verify geometrically.
  std::vector<uint32_t> keep;
  keep.reserve(max_features);
  std::vector<bool> taken(n, false);
  for (const Landmark& l : node.landmarks) {
    if (keep.size() == max_features) break;
    if (l.keypoint < n && !taken[l.keypoint]) {
      taken[l.keypoint] = true;
      keep.push_back(l.keypoint);
    }
  }
  for (uint32_t i = 0; i < n && keep.size() < max_features; ++i)
    if (!taken[i]) {
      taken[i] = true;
      keep.push_back(i);
    }
  std::sort(keep.begin(), keep.end());
  std::vector<uint32_t> renumber(n, UINT32_MAX);
  for (uint32_t k = 0; k < keep.size(); ++k) renumber[keep[k]] = k;

  const uint32_t sz = node.descriptors.size;
  if (!keep.empty()) {
    out.descriptors.kind = node.descriptors.kind;
    out.descriptors.size = sz;
    out.descriptors.data.reserve(keep.size() * size_t{sz});
    for (uint32_t i : keep) {
      auto first = node.descriptors.data.begin() + static_cast<std::ptrdiff_t>(size_t{i} * sz);
      out.descriptors.data.insert(out.descriptors.data.end(), first, first + sz);
    }
  }
  if (!node.keypoints.empty())
    for (uint32_t i : keep) out.keypoints.push_back(node.keypoints[i]);
  for (const Landmark& l : node.landmarks)
    if (l.keypoint < n && renumber[l.keypoint] != UINT32_MAX)
      out.landmarks.push_back({renumber[l.keypoint], l.position});
  return out;
}

Result<Sample> make_sample(std::span<const Node> recent, std::span<const double> values,
                           const SampleOptions& o) {
  if (values.size() != recent.size())
    return Error(Code::invalid, "sample: {} values for {} nodes", values.size(), recent.size());
  if (o.budget_bytes < kSampleHeaderBytes || o.budget_bytes - kSampleHeaderBytes < o.overhead_bytes)
    return Error(Code::invalid, "sample: budget of {} bytes cannot hold even an empty sample ({} + {} overhead)",
                 o.budget_bytes, kSampleHeaderBytes, o.overhead_bytes);
  for (size_t i = 0; i < values.size(); ++i)
    if (!std::isfinite(values[i]))
      return Error(Code::invalid, "sample: value of node {} is not finite", recent[i].id.to_string());
  std::vector<size_t> order(recent.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    if (values[a] != values[b]) return values[a] > values[b];
    return recent[a].id < recent[b].id;
  });
  {
    std::set<Uuid> ids;
    for (const Node& n : recent)
      if (!ids.insert(n.id).second) return Error(Code::invalid, "sample: node {} appears twice", n.id.to_string());
  }

  Sample s;
  size_t room = o.budget_bytes - kSampleHeaderBytes - o.overhead_bytes;
  std::string blob;
  for (size_t i : order) {
    // Every node is checked even once the budget is spent, so whether a bad node is reported
    // does not depend on the budget.
    Node d = downsample(recent[i], o.max_features);
    Status st = canonicalize(d);
    if (!st.ok()) return Error(Code::invalid, "sample: node {}: {}", recent[i].id.to_string(), st.message());
    blob.clear();
    encode_to(d, blob);
    if (blob.size() + 4 > room) continue;
    room -= blob.size() + 4;
    s.nodes.push_back(std::move(d));
  }
  return s;
}

}  // namespace xmap
