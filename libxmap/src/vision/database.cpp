#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "xmap/vision/vocabulary.h"

namespace xmap::vision {

uint32_t Database::add(const BowVector& bow) {
  auto entry = static_cast<uint32_t>(entries_++);
  for (const auto& [word, weight] : bow.words) {
    if (word >= inverted_.size()) inverted_.resize(size_t(word) + 1);
    inverted_[word].emplace_back(entry, weight);
  }
  return entry;
}

std::vector<Database::Hit> Database::query(const BowVector& bow, size_t max_results, float min_score) const {
  // Each entry's terms arrive in the query's word order, the order Vocabulary::score sums
  // them in, so both give the same float. The accumulator holds only the entries touched.
  size_t postings = 0;
  for (const auto& [word, q] : bow.words)
    if (word < inverted_.size()) postings += inverted_[word].size();
  std::unordered_map<uint32_t, double> sums;
  sums.reserve(std::min(postings, entries_));
  for (const auto& [word, q] : bow.words) {
    if (word >= inverted_.size()) continue;
    double x = q;
    for (const auto& [entry, w] : inverted_[word]) {
      double y = w;
      sums[entry] += std::fabs(x) + std::fabs(y) - std::fabs(x - y);
    }
  }
  std::vector<Hit> hits;
  for (const auto& [entry, s] : sums) {
    float score = std::clamp(static_cast<float>(0.5 * s), 0.0f, 1.0f);
    if (score >= min_score) hits.push_back({entry, score});
  }
  auto better = [](const Hit& a, const Hit& b) { return a.score != b.score ? a.score > b.score : a.entry < b.entry; };
  if (max_results && hits.size() > max_results) {
    std::partial_sort(hits.begin(), hits.begin() + ptrdiff_t(max_results), hits.end(), better);
    hits.resize(max_results);
  } else {
    std::sort(hits.begin(), hits.end(), better);
  }
  return hits;
}

}  // namespace xmap::vision
