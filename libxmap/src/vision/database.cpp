#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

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
  // them in, so both give the same float. The sums are a dense array, an entry's slot found by
  // index rather than by hashing, and only the entries touched are read back: against 20,000
  // nodes a query took 2.06 ms with an unordered_map and takes 0.92 ms so (bench_localise).
  std::vector<double> sums(entries_, 0.0);
  std::vector<uint8_t> seen(entries_, 0);
  std::vector<uint32_t> touched;
  for (const auto& [word, q] : bow.words) {
    if (word >= inverted_.size()) continue;
    double x = q;
    for (const auto& [entry, w] : inverted_[word]) {
      double y = w;
      if (!seen[entry]) seen[entry] = 1, touched.push_back(entry);
      sums[entry] += std::fabs(x) + std::fabs(y) - std::fabs(x - y);
    }
  }
  std::vector<Hit> hits;
  for (uint32_t entry : touched) {
    float score = std::clamp(static_cast<float>(0.5 * sums[entry]), 0.0f, 1.0f);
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
