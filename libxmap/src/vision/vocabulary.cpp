#include "xmap/vision/vocabulary.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <deque>
#include <limits>

namespace xmap::vision {

namespace {

// A descriptor as four 64-bit words, loaded little-endian so that bit b of byte j is bit
// 8*(j%8)+b of word j/8 on every machine: the majority vote then sets the same bits everywhere.
struct Desc {
  uint64_t w[4];
};

Desc load(const uint8_t* p) {
  Desc d;
  if constexpr (std::endian::native == std::endian::little) {
    std::memcpy(d.w, p, sizeof d.w);
    return d;
  }
  for (int i = 0; i < 4; ++i) {
    uint64_t v = 0;
    for (int b = 7; b >= 0; --b) v = (v << 8) | p[i * 8 + b];
    d.w[i] = v;
  }
  return d;
}

void store(const Desc& d, uint8_t* p) {
  for (int i = 0; i < 4; ++i)
    for (int b = 0; b < 8; ++b) p[i * 8 + b] = static_cast<uint8_t>(d.w[i] >> (8 * b));
}

// Bit counting without the POPCNT instruction, which the x86-64 baseline lacks (std::popcount
// then calls libgcc, one call a word): the per-byte counts of the four words are summed before
// the multiply that adds them up.
inline uint32_t hamming(const Desc& a, const Desc& b) {
  constexpr uint64_t m1 = 0x5555555555555555ULL, m2 = 0x3333333333333333ULL, m4 = 0x0f0f0f0f0f0f0f0fULL;
  uint64_t bytes = 0;
  for (int i = 0; i < 4; ++i) {
    uint64_t x = a.w[i] ^ b.w[i];
    x -= (x >> 1) & m1;
    x = (x & m2) + ((x >> 2) & m2);
    bytes += (x + (x >> 4)) & m4;  // each byte <= 8, so four words sum to <= 32 a byte
  }
  // In 16-bit lanes before the multiply: all 256 bits differing would overflow a byte.
  uint64_t shorts = (bytes & 0x00ff00ff00ff00ffULL) + ((bytes >> 8) & 0x00ff00ff00ff00ffULL);
  return static_cast<uint32_t>((shorts * 0x0001000100010001ULL) >> 48);
}

inline bool same(const Desc& a, const Desc& b) {
  return a.w[0] == b.w[0] && a.w[1] == b.w[1] && a.w[2] == b.w[2] && a.w[3] == b.w[3];
}

// splitmix64: a PRNG whose output is fixed by its definition, unlike std:: distributions.
struct SplitMix64 {
  uint64_t s;
  uint64_t next() {
    uint64_t z = (s += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  // Uniform in [0, n) for n > 0; the modulo bias is below 2^-30 for the n training sees.
  uint64_t below(uint64_t n) { return next() % n; }
};

// Bit counts of many descriptors. Eight bit planes of each word are summed in byte lanes (at
// most 255 additions before a lane could overflow), so counting costs 32 adds a descriptor
// instead of 256.
class BitCounter {
 public:
  void add(const Desc& d) {
    for (int i = 0; i < 4; ++i)
      for (int b = 0; b < 8; ++b) lanes_[i][b] += (d.w[i] >> b) & 0x0101010101010101ULL;
    ++n_;
    if (++pending_ == 255) flush();
  }
  // Bit j set when more than half the descriptors have it (ties to 0).
  Desc majority() {
    flush();
    Desc m{};
    for (int i = 0; i < 4; ++i)
      for (int bit = 0; bit < 64; ++bit)
        if (2 * uint64_t(counts_[i][bit]) > n_) m.w[i] |= uint64_t(1) << bit;
    return m;
  }

 private:
  void flush() {
    for (int i = 0; i < 4; ++i)
      for (int b = 0; b < 8; ++b) {
        for (int lane = 0; lane < 8; ++lane) counts_[i][lane * 8 + b] += uint32_t((lanes_[i][b] >> (8 * lane)) & 0xff);
        lanes_[i][b] = 0;
      }
    pending_ = 0;
  }
  uint64_t lanes_[4][8] = {};
  uint32_t counts_[4][64] = {};
  uint64_t n_ = 0;
  uint32_t pending_ = 0;
};

// Index of the nearest centre, ties to the lowest index.
inline uint32_t nearest(const Desc& d, const Desc* centres, uint32_t n) {
  uint32_t best = 0, best_d = hamming(d, centres[0]);
  for (uint32_t c = 1; c < n; ++c) {
    uint32_t h = hamming(d, centres[c]);
    if (h < best_d) best_d = h, best = c;
  }
  return best;
}

constexpr uint32_t kNoWord = 0xffffffffu;
constexpr size_t kRecordBytes = kDescriptorBytes + 16;
constexpr std::string_view kMagic = "xmap-vocabulary 1\n";
constexpr uint32_t kMaxK = 256, kMaxLevels = 16;

void put32(std::string* out, uint32_t v) {
  for (int b = 0; b < 4; ++b) out->push_back(static_cast<char>((v >> (8 * b)) & 0xff));
}

uint32_t get32(const char* p) {
  uint32_t v = 0;
  for (int b = 3; b >= 0; --b) v = (v << 8) | static_cast<uint8_t>(p[b]);
  return v;
}

}  // namespace

// Builds the tree breadth first, so that node ids (and hence word ids) are in BFS order and
// the children of a node are contiguous.
class VocabularyBuilder {
 public:
  VocabularyBuilder(std::span<const uint8_t> descriptors, const VocabularyParams& params)
      : p_(params), rng_{0x786d61702d766f63ULL ^ params.seed} {
    size_t n = descriptors.size() / kDescriptorBytes;
    work_.resize(n);
    for (size_t i = 0; i < n; ++i) work_[i] = load(&descriptors[i * kDescriptorBytes]);
    scratch_.resize(n);
    assign_.resize(n);
  }

  Vocabulary build() {
    Vocabulary v;
    v.k_ = p_.k;
    v.levels_ = p_.levels;
    v.nodes_.emplace_back();
    struct Pending {
      uint32_t node, depth;
      size_t begin, end;
    };
    std::deque<Pending> queue;
    queue.push_back({0, 0, 0, work_.size()});
    std::vector<Desc> centres;
    std::vector<size_t> bounds;
    while (!queue.empty()) {
      Pending at = queue.front();
      queue.pop_front();
      cluster(at.begin, at.end, &centres, &bounds);
      auto first = static_cast<uint32_t>(v.nodes_.size());
      v.nodes_[at.node].first_child = first;
      v.nodes_[at.node].children = static_cast<uint32_t>(centres.size());
      for (size_t c = 0; c < centres.size(); ++c) {
        Vocabulary::TreeNode child;
        store(centres[c], child.descriptor);
        v.nodes_.push_back(child);
        size_t b = bounds[c], e = bounds[c + 1];
        // A cluster of one distinct descriptor cannot be split: it is a leaf already.
        bool uniform = std::all_of(work_.begin() + ptrdiff_t(b) + 1, work_.begin() + ptrdiff_t(e),
                                   [&](const Desc& d) { return same(d, work_[b]); });
        if (at.depth + 1 < p_.levels && !uniform) queue.push_back({first + uint32_t(c), at.depth + 1, b, e});
      }
    }
    for (uint32_t i = 0; i < v.nodes_.size(); ++i)
      if (v.nodes_[i].children == 0) {
        v.nodes_[i].word = static_cast<WordId>(v.word_node_.size());
        v.word_node_.push_back(i);
      } else {
        v.nodes_[i].word = kNoWord;
      }
    v.words_ = static_cast<uint32_t>(v.word_node_.size());
    return v;
  }

 private:
  // Splits work_[begin, end) into at most k clusters, reorders the range so that each cluster
  // is contiguous (stably), and returns the centres and the cluster bounds.
  void cluster(size_t begin, size_t end, std::vector<Desc>* centres, std::vector<size_t>* bounds) {
    size_t n = end - begin;
    const Desc* d = work_.data() + begin;
    centres->clear();
    if (n <= p_.k) {
      // As DBoW2: too few to cluster, so each (distinct) descriptor becomes a child.
      for (size_t i = 0; i < n; ++i)
        if (std::none_of(centres->begin(), centres->end(), [&](const Desc& c) { return same(c, d[i]); }))
          centres->push_back(d[i]);
    } else {
      seed(d, n, centres);
      auto k = static_cast<uint32_t>(centres->size());
      uint32_t* a = assign_.data() + begin;
      for (size_t i = 0; i < n; ++i) a[i] = nearest(d[i], centres->data(), k);
      for (uint32_t round = 0; round < p_.iterations; ++round) {
        std::vector<BitCounter> counters(k);
        for (size_t i = 0; i < n; ++i) counters[a[i]].add(d[i]);
        for (uint32_t c = 0; c < k; ++c) (*centres)[c] = counters[c].majority();
        bool changed = false;
        for (size_t i = 0; i < n; ++i) {
          uint32_t c = nearest(d[i], centres->data(), k);
          changed |= c != a[i];
          a[i] = c;
        }
        if (!changed) break;
      }
    }
    // Reassign against the final centres (identity for the trivial case), then drop empty
    // clusters: a descriptor then descends exactly as transform() will send it.
    auto k = static_cast<uint32_t>(centres->size());
    uint32_t* a = assign_.data() + begin;
    std::vector<size_t> count(k, 0);
    for (size_t i = 0; i < n; ++i) ++count[a[i] = nearest(d[i], centres->data(), k)];
    std::vector<uint32_t> remap(k);
    std::vector<Desc> kept;
    for (uint32_t c = 0; c < k; ++c)
      if (count[c]) remap[c] = static_cast<uint32_t>(kept.size()), kept.push_back((*centres)[c]);
    *centres = std::move(kept);
    bounds->assign(centres->size() + 1, 0);
    for (uint32_t c = 0; c < k; ++c)
      if (count[c]) (*bounds)[remap[c] + 1] = count[c];
    for (size_t c = 0; c < centres->size(); ++c) (*bounds)[c + 1] += (*bounds)[c];
    std::vector<size_t> fill(bounds->begin(), bounds->end() - 1);
    for (size_t i = 0; i < n; ++i) scratch_[begin + fill[remap[a[i]]]++] = d[i];
    std::copy(scratch_.begin() + ptrdiff_t(begin), scratch_.begin() + ptrdiff_t(end), work_.begin() + ptrdiff_t(begin));
    for (size_t& b : *bounds) b += begin;
  }

  // k-means++: the first centre uniformly, each next one with probability proportional to its
  // squared distance to the nearest centre so far. Stops early when every descriptor equals a
  // centre.
  void seed(const Desc* d, size_t n, std::vector<Desc>* centres) {
    std::vector<uint32_t> dist(n);
    centres->push_back(d[rng_.below(n)]);
    uint64_t total = 0;
    for (size_t i = 0; i < n; ++i) total += uint64_t(dist[i] = hamming(d[i], centres->back())) * dist[i];
    while (centres->size() < p_.k && total > 0) {
      uint64_t r = rng_.below(total), acc = 0;
      size_t pick = 0;
      for (; pick < n; ++pick) {
        acc += uint64_t(dist[pick]) * dist[pick];
        if (acc > r) break;
      }
      centres->push_back(d[pick]);
      total = 0;
      for (size_t i = 0; i < n; ++i) {
        uint32_t h = hamming(d[i], centres->back());
        if (h < dist[i]) dist[i] = h;
        total += uint64_t(dist[i]) * dist[i];
      }
    }
  }

  VocabularyParams p_;
  SplitMix64 rng_;
  std::vector<Desc> work_, scratch_;
  std::vector<uint32_t> assign_;
};

Result<Vocabulary> Vocabulary::train(std::span<const uint8_t> descriptors, std::span<const uint32_t> image_of,
                                     const VocabularyParams& params) {
  if (params.k < 2 || params.k > kMaxK)
    return Error(Code::invalid, "vocabulary: k must be in 2..{}, not {}", kMaxK, params.k);
  if (params.levels < 1 || params.levels > kMaxLevels)
    return Error(Code::invalid, "vocabulary: levels must be in 1..{}, not {}", kMaxLevels, params.levels);
  if (descriptors.size() % kDescriptorBytes != 0)
    return Error(Code::invalid, "vocabulary: {} bytes is not a whole number of {}-byte descriptors",
                 descriptors.size(), kDescriptorBytes);
  size_t n = descriptors.size() / kDescriptorBytes;
  if (image_of.size() != n)
    return Error(Code::invalid, "vocabulary: {} descriptors but {} image indexes", n, image_of.size());
  if (n < params.k) return Error(Code::invalid, "vocabulary: {} descriptors are fewer than k={}", n, params.k);
  if (n > std::numeric_limits<uint32_t>::max() / 2) return Error(Code::invalid, "vocabulary: too many descriptors");

  Vocabulary v = VocabularyBuilder(descriptors, params).build();

  // DBoW2's idf: log(images / images holding the word), counted by quantising each training
  // descriptor through the finished tree.
  std::vector<std::pair<uint32_t, WordId>> seen(n);
  for (size_t i = 0; i < n; ++i) seen[i] = {image_of[i], v.quantise(&descriptors[i * kDescriptorBytes], 0, nullptr)};
  std::sort(seen.begin(), seen.end());
  seen.erase(std::unique(seen.begin(), seen.end()), seen.end());
  std::vector<uint32_t> holders(v.words_, 0);
  uint64_t images = 0;
  for (size_t i = 0; i < seen.size(); ++i) {
    ++holders[seen[i].second];
    if (i == 0 || seen[i].first != seen[i - 1].first) ++images;
  }
  for (WordId w = 0; w < v.words_; ++w)
    v.nodes_[v.word_node_[w]].idf =
        holders[w] ? static_cast<float>(std::log(double(images) / double(holders[w]))) : 0.0f;
  return v;
}

WordId Vocabulary::quantise(const uint8_t* descriptor, uint32_t levels_up, TreeNodeId* node) const {
  if (nodes_.empty()) {
    if (node) *node = 0;
    return 0;
  }
  Desc d = load(descriptor);
  // The direct-index node is the deepest on the path no deeper than levels - levels_up.
  uint32_t target = levels_up >= levels_ ? 0 : levels_ - levels_up;
  uint32_t at = 0, depth = 0, marked = 0;
  while (nodes_[at].children) {
    const TreeNode& p = nodes_[at];
    uint32_t best = p.first_child, best_d = std::numeric_limits<uint32_t>::max();
    for (uint32_t c = p.first_child; c < p.first_child + p.children; ++c) {
      uint32_t h = hamming(d, load(nodes_[c].descriptor));
      if (h < best_d) best_d = h, best = c;
    }
    at = best;
    if (++depth <= target) marked = at;
  }
  if (node) *node = marked;
  return nodes_[at].word;
}

void Vocabulary::transform(std::span<const uint8_t> descriptors, BowVector* bow, FeatureVector* direct,
                           uint32_t levels_up) const {
  size_t n = descriptors.size() / kDescriptorBytes;
  std::vector<std::pair<WordId, uint32_t>> words(n);
  std::vector<std::pair<TreeNodeId, uint32_t>> nodes(direct ? n : 0);
  for (size_t i = 0; i < n; ++i) {
    TreeNodeId at = 0;
    words[i] = {quantise(&descriptors[i * kDescriptorBytes], levels_up, &at), static_cast<uint32_t>(i)};
    if (direct) nodes[i] = {at, static_cast<uint32_t>(i)};
  }
  if (bow) {
    bow->words.clear();
    if (!nodes_.empty()) {
      std::sort(words.begin(), words.end());
      // tf-idf, then L1 normalisation; words of idf 0 carry no weight and are left out, as DBoW2.
      std::vector<std::pair<WordId, double>> w;
      double sum = 0;
      for (size_t i = 0; i < n;) {
        size_t j = i;
        while (j < n && words[j].first == words[i].first) ++j;
        double weight = double(j - i) / double(n) * double(nodes_[word_node_[words[i].first]].idf);
        if (weight > 0) w.emplace_back(words[i].first, weight), sum += weight;
        i = j;
      }
      bow->words.reserve(w.size());
      for (auto& [id, x] : w) bow->words.emplace_back(id, static_cast<float>(x / sum));
    }
  }
  if (direct) {
    direct->nodes.clear();
    if (!nodes_.empty()) {
      std::sort(nodes.begin(), nodes.end());
      for (size_t i = 0; i < n; ++i) {
        if (i == 0 || nodes[i].first != nodes[i - 1].first) direct->nodes.emplace_back(nodes[i].first, std::vector<uint32_t>());
        direct->nodes.back().second.push_back(nodes[i].second);
      }
    }
  }
}

float Vocabulary::score(const BowVector& a, const BowVector& b) {
  // Over common words only: |a|+|b|-|a-b| is zero where one side is absent.
  double s = 0;
  auto i = a.words.begin(), j = b.words.begin();
  while (i != a.words.end() && j != b.words.end()) {
    if (i->first < j->first) {
      ++i;
    } else if (j->first < i->first) {
      ++j;
    } else {
      double x = i->second, y = j->second;
      s += std::fabs(x) + std::fabs(y) - std::fabs(x - y);
      ++i, ++j;
    }
  }
  return std::clamp(static_cast<float>(0.5 * s), 0.0f, 1.0f);
}

std::string Vocabulary::serialize() const {
  std::string out(kMagic);
  out += fmt::format("k={} levels={} words={} nodes={}\n", k_, levels_, words_, nodes_.size());
  out.reserve(out.size() + nodes_.size() * kRecordBytes);
  for (const TreeNode& t : nodes_) {
    out.append(reinterpret_cast<const char*>(t.descriptor), kDescriptorBytes);
    put32(&out, t.first_child);
    put32(&out, t.children);
    put32(&out, t.children ? kNoWord : t.word);
    put32(&out, t.children ? 0u : std::bit_cast<uint32_t>(t.idf));
  }
  return out;
}

namespace {

// "key=N" with N decimal, no sign, no leading zero, at most `max`.
bool take_field(std::string_view* line, std::string_view key, char end, uint64_t max, uint64_t* out) {
  if (line->substr(0, key.size()) != key || line->size() <= key.size() || (*line)[key.size()] != '=')
    return false;
  line->remove_prefix(key.size() + 1);
  size_t stop = line->find(end);
  if (stop == std::string_view::npos || stop == 0) return false;
  std::string_view num = line->substr(0, stop);
  if (num.size() > 1 && num[0] == '0') return false;
  auto [p, ec] = std::from_chars(num.data(), num.data() + num.size(), *out);
  if (ec != std::errc() || p != num.data() + num.size() || *out > max) return false;
  line->remove_prefix(stop + 1);
  return true;
}

}  // namespace

Result<Vocabulary> Vocabulary::parse(std::string_view bytes) {
  if (bytes.substr(0, kMagic.size()) != kMagic) {
    if (bytes.substr(0, 16) == kMagic.substr(0, 16))
      return Error(Code::invalid, "vocabulary: unsupported version (expected 'xmap-vocabulary 1')");
    return Error(Code::invalid, "vocabulary: not an xmap vocabulary (no 'xmap-vocabulary 1' header)");
  }
  std::string_view rest = bytes.substr(kMagic.size());
  size_t nl = rest.find('\n');
  if (nl == std::string_view::npos || nl > 200) return Error(Code::invalid, "vocabulary: truncated header");
  std::string_view line = rest.substr(0, nl + 1);
  uint64_t k = 0, levels = 0, words = 0, count = 0;
  if (!take_field(&line, "k", ' ', kMaxK, &k) || !take_field(&line, "levels", ' ', kMaxLevels, &levels) ||
      !take_field(&line, "words", ' ', std::numeric_limits<uint32_t>::max(), &words) ||
      !take_field(&line, "nodes", '\n', std::numeric_limits<uint32_t>::max(), &count) || !line.empty())
    return Error(Code::invalid, "vocabulary: malformed header line (expected 'k=K levels=L words=W nodes=N')");
  if (k < 2) return Error(Code::invalid, "vocabulary: k={} is below 2", k);
  if (levels < 1) return Error(Code::invalid, "vocabulary: levels=0");
  if (count < 2 || words < 1) return Error(Code::invalid, "vocabulary: empty tree");
  if (words >= count) return Error(Code::invalid, "vocabulary: {} words need more than {} nodes", words, count);
  std::string_view body = rest.substr(nl + 1);
  if (body.size() / kRecordBytes < count)
    return Error(Code::invalid, "vocabulary: truncated: {} nodes need {} bytes, {} present", count,
                 count * kRecordBytes, body.size());
  if (body.size() != count * kRecordBytes)
    return Error(Code::invalid, "vocabulary: {} bytes of trailing data", body.size() - count * kRecordBytes);

  Vocabulary v;
  v.k_ = static_cast<uint32_t>(k);
  v.levels_ = static_cast<uint32_t>(levels);
  v.words_ = static_cast<uint32_t>(words);
  v.nodes_.resize(count);
  v.word_node_.assign(words, kNoWord);
  std::vector<uint8_t> depth(count, 0);
  uint64_t next_child = 1, leaves = 0;
  for (uint32_t i = 0; i < count; ++i) {
    if (i > 0 && i >= next_child) return Error(Code::invalid, "vocabulary: node {} has no parent", i);
    const char* r = body.data() + size_t(i) * kRecordBytes;
    TreeNode& t = v.nodes_[i];
    std::memcpy(t.descriptor, r, kDescriptorBytes);
    t.first_child = get32(r + kDescriptorBytes);
    t.children = get32(r + kDescriptorBytes + 4);
    uint32_t word = get32(r + kDescriptorBytes + 8);
    uint32_t idf_bits = get32(r + kDescriptorBytes + 12);
    if (i == 0 && std::any_of(t.descriptor, t.descriptor + kDescriptorBytes, [](uint8_t b) { return b; }))
      return Error(Code::invalid, "vocabulary: root node has a descriptor");
    if (i == 0 && t.children == 0) return Error(Code::invalid, "vocabulary: root node has no children");
    if (t.children > k) return Error(Code::invalid, "vocabulary: node {} has {} children, more than k={}", i, t.children, k);
    if (t.children == 0) {
      if (t.first_child != 0) return Error(Code::invalid, "vocabulary: leaf node {} names a first child", i);
      if (word >= words) return Error(Code::invalid, "vocabulary: node {} has word {} outside 0..{}", i, word, words - 1);
      if (v.word_node_[word] != kNoWord)
        return Error(Code::invalid, "vocabulary: word {} appears at nodes {} and {}", word, v.word_node_[word], i);
      float idf = std::bit_cast<float>(idf_bits);
      if (!std::isfinite(idf) || std::signbit(idf))
        return Error(Code::invalid, "vocabulary: node {} has idf {} (must be finite and non-negative)", i, idf);
      t.word = word;
      t.idf = idf;
      v.word_node_[word] = i;
      ++leaves;
    } else {
      // Breadth-first order: the children of successive internal nodes follow each other.
      if (t.first_child != next_child)
        return Error(Code::invalid, "vocabulary: node {} children start at {}, expected {}", i, t.first_child, next_child);
      if (next_child + t.children > count)
        return Error(Code::invalid, "vocabulary: node {} children run past the {} nodes", i, count);
      if (depth[i] >= levels)
        return Error(Code::invalid, "vocabulary: node {} at depth {} has children but levels={}", i, depth[i], levels);
      if (word != kNoWord || idf_bits != 0)
        return Error(Code::invalid, "vocabulary: inner node {} carries a word or an idf", i);
      for (uint32_t c = t.first_child; c < t.first_child + t.children; ++c) depth[c] = uint8_t(depth[i] + 1);
      next_child += t.children;
      t.word = kNoWord;
    }
  }
  if (next_child != count) return Error(Code::invalid, "vocabulary: nodes {}..{} have no parent", next_child, count - 1);
  if (leaves != words) return Error(Code::invalid, "vocabulary: {} leaves but words={}", leaves, words);
  return v;
}

}  // namespace xmap::vision
