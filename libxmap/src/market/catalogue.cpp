#include "xmap/market/catalogue.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <deque>
#include <set>

#include <fmt/format.h>

namespace xmap {
namespace {

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    char x = a[i];
    if (x >= 'A' && x <= 'Z') x = static_cast<char>(x - 'A' + 'a');
    if (x != b[i]) return false;
  }
  return true;
}

void sort_unique(std::vector<std::string>& v) {
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
}

class LabelPolicy final : public ProductPolicy {
 public:
  explicit LabelPolicy(std::map<std::string, std::vector<std::string>> topology) : topology_(std::move(topology)) {
    for (auto& [p, next] : topology_) {
      sort_unique(next);
      std::erase(next, p);
    }
  }
  std::string name() const override { return "label"; }
  std::optional<std::string> product(const Node& node) const override { return node.product; }
  std::vector<std::string> adjacent(const std::string& product) const override {
    if (auto it = topology_.find(product); it != topology_.end()) return it->second;
    // "NAME/NN": a non-empty name, a slash, exactly two digits.
    const size_t n = product.size();
    if (n < 4 || product[n - 3] != '/') return {};
    const char d1 = product[n - 2], d0 = product[n - 1];
    if (d1 < '0' || d1 > '9' || d0 < '0' || d0 > '9') return {};
    const int block = (d1 - '0') * 10 + (d0 - '0');
    const std::string stem = product.substr(0, n - 2);
    std::vector<std::string> out;
    if (block >= 1) out.push_back(fmt::format("{}{:02d}", stem, block - 1));
    if (block <= 98) out.push_back(fmt::format("{}{:02d}", stem, block + 1));
    return out;
  }

 private:
  std::map<std::string, std::vector<std::string>> topology_;
};

constexpr double kMaxCell = 9007199254740992.0;  // 2^53: beyond, cells stop being integers

std::string gps_name(int64_t x, int64_t y) { return fmt::format("gps/{}/{}", x, y); }

std::optional<int64_t> parse_i64(std::string_view s) {
  int64_t v = 0;
  auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size() || s.empty()) return std::nullopt;
  // Only the form gps_name writes: no leading zeros, no "-0".
  if ((s[0] == '0' && s.size() > 1) || (s[0] == '-' && (s.size() < 2 || s[1] == '0'))) return std::nullopt;
  return v;
}

class GpsPolicy final : public ProductPolicy {
 public:
  explicit GpsPolicy(double cell) : cell_(cell) {}
  std::string name() const override { return "gps"; }
  std::optional<std::string> product(const Node& node) const override {
    if (!(std::isfinite(cell_) && cell_ > 0)) return std::nullopt;
    auto x = node.quality.find("gps_x"), y = node.quality.find("gps_y");
    if (x == node.quality.end() || y == node.quality.end()) return std::nullopt;
    if (!std::isfinite(x->second) || !std::isfinite(y->second)) return std::nullopt;
    const double cx = std::floor(x->second / cell_), cy = std::floor(y->second / cell_);
    if (!(std::abs(cx) <= kMaxCell && std::abs(cy) <= kMaxCell)) return std::nullopt;
    return gps_name(static_cast<int64_t>(cx), static_cast<int64_t>(cy));
  }
  std::vector<std::string> adjacent(const std::string& product) const override {
    std::string_view s = product;
    if (!s.starts_with("gps/")) return {};
    s.remove_prefix(4);
    const size_t slash = s.find('/');
    if (slash == std::string_view::npos) return {};
    auto x = parse_i64(s.substr(0, slash)), y = parse_i64(s.substr(slash + 1));
    const int64_t lim = static_cast<int64_t>(kMaxCell);
    if (!x || !y || *x < -lim || *x > lim || *y < -lim || *y > lim) return {};
    std::vector<std::string> out;
    for (int64_t dx = -1; dx <= 1; ++dx)
      for (int64_t dy = -1; dy <= 1; ++dy) {
        const int64_t nx = *x + dx, ny = *y + dy;
        if ((dx || dy) && std::abs(nx) <= lim && std::abs(ny) <= lim) out.push_back(gps_name(nx, ny));
      }
    std::sort(out.begin(), out.end());
    return out;
  }

 private:
  double cell_;
};

}  // namespace

std::unique_ptr<ProductPolicy> make_label_policy(std::map<std::string, std::vector<std::string>> topology) {
  return std::make_unique<LabelPolicy>(std::move(topology));
}

std::unique_ptr<ProductPolicy> make_gps_policy(double cell_metres) { return std::make_unique<GpsPolicy>(cell_metres); }

std::map<std::string, std::vector<Uuid>> itemise(std::span<const Node> nodes, const ProductPolicy& policy) {
  std::map<std::string, std::vector<Uuid>> wares;
  for (const Node& n : nodes) wares[policy.product(n).value_or("")].push_back(n.id);
  for (auto& [p, ids] : wares) {
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  }
  return wares;
}

std::vector<Advisory> advisories(const Ledger& ledger) {
  std::vector<Advisory> out;
  // product_beliefs is ordered by (product, seller): each product's sellers are contiguous
  // and in name order, so a strict > keeps the smaller name on ties.
  for (const auto& [key, b] : ledger.product_beliefs) {
    if (b.count == 0) continue;
    const auto& [product, seller] = key;
    if (out.empty() || out.back().product != product) out.push_back({product, seller, b.mean, b.count});
    else if (b.mean > out.back().mean) out.back() = {product, seller, b.mean, b.count};
  }
  return out;
}

std::vector<Advertisement> advertisements(const Ledger& ledger, size_t top) {
  std::vector<Advertisement> out;
  for (const auto& [product, ids] : ledger.sold)
    if (product != "*" && !ids.empty()) out.push_back({product, ids.size()});
  std::stable_sort(out.begin(), out.end(), [](const Advertisement& a, const Advertisement& b) {
    return a.sold != b.sold ? a.sold > b.sold : a.product < b.product;
  });
  if (out.size() > top) out.resize(top);
  return out;
}

const char* shopping_name(Shopping s) {
  switch (s) {
    case Shopping::current: return "current";
    case Shopping::window: return "window";
    case Shopping::recommend: return "recommend";
  }
  return "?";
}

std::optional<Shopping> parse_shopping(std::string_view name) {
  for (Shopping s : {Shopping::current, Shopping::window, Shopping::recommend})
    if (iequals(name, shopping_name(s))) return s;
  return std::nullopt;
}

std::vector<Want> shopping_list(Shopping shopping, const std::string& current, const ProductPolicy& policy,
                                uint32_t window_width, std::span<const Advisory> peer_advisories,
                                const std::map<std::string, std::vector<Advertisement>>& peer_ads,
                                const Ledger& ledger) {
  std::vector<Want> list{{current, std::nullopt}};
  if (shopping == Shopping::window) {
    std::set<std::string> seen{current};
    std::vector<std::string> ring{current};
    for (uint32_t hop = 1; hop <= window_width && !ring.empty(); ++hop) {
      std::vector<std::string> next;
      for (const std::string& p : ring)
        for (std::string& q : policy.adjacent(p))
          if (seen.insert(q).second) next.push_back(std::move(q));
      std::sort(next.begin(), next.end());
      for (const std::string& q : next) list.push_back({q, std::nullopt});
      ring = std::move(next);
    }
  } else if (shopping == Shopping::recommend) {
    struct Tally {
      uint64_t votes = 0;
      double best_mean = 0;
    };
    std::map<std::string, Tally> tally;
    auto vote = [&](const Advisory& a) {
      if (a.product != current) return;
      Tally& t = tally[a.seller];
      t.best_mean = t.votes == 0 ? a.mean : std::max(t.best_mean, a.mean);
      ++t.votes;
    };
    for (const Advisory& a : advisories(ledger)) vote(a);
    for (const Advisory& a : peer_advisories) vote(a);
    const std::string* favourite = nullptr;
    const Tally* fav = nullptr;
    for (const auto& [seller, t] : tally)  // name order: strict comparisons keep the smaller
      if (!fav || t.votes > fav->votes || (t.votes == fav->votes && t.best_mean > fav->best_mean)) {
        favourite = &seller;
        fav = &t;
      }
    if (favourite) {
      auto ads = peer_ads.find(*favourite);
      const Advertisement* best = nullptr;
      if (ads != peer_ads.end())
        for (const Advertisement& ad : ads->second)
          if (!best || ad.sold > best->sold || (ad.sold == best->sold && ad.product < best->product)) best = &ad;
      if (best) list.push_back({best->product, *favourite});
    }
  }
  return list;
}

}  // namespace xmap
