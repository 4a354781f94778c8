#include "xmap/market/tender.h"

#include <algorithm>
#include <cmath>
#include <set>

namespace xmap {
namespace {

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    char x = a[i], y = b[i];
    if (x >= 'A' && x <= 'Z') x = static_cast<char>(x - 'A' + 'a');
    if (x != y) return false;
  }
  return true;
}

const Belief* belief_of(const Ledger& l, const std::string& seller) {
  auto it = l.beliefs.find(seller);
  return it == l.beliefs.end() || it->second.count == 0 ? nullptr : &it->second;
}

// floor(x · n) for x in [0, 1), kept below n whatever the rounding.
size_t pick(double x, size_t n) {
  double f = std::floor(x * static_cast<double>(n));
  size_t i = f > 0 ? static_cast<size_t>(f) : 0;
  return std::min(i, n - 1);
}

}  // namespace

const char* strategy_name(Strategy s) {
  switch (s) {
    case Strategy::all: return "all";
    case Strategy::explore: return "bandit-explore";
    case Strategy::exploit: return "bandit-exploit";
    case Strategy::explore_exploit: return "bandit-explore-exploit";
    case Strategy::central: return "central";
  }
  return "?";
}

std::optional<Strategy> parse_strategy(std::string_view name) {
  for (Strategy s : {Strategy::all, Strategy::explore, Strategy::exploit, Strategy::explore_exploit,
                     Strategy::central})
    if (iequals(name, strategy_name(s))) return s;
  return std::nullopt;
}

const char* exploit_rule_name(ExploitRule r) { return r == ExploitRule::tender ? "tender" : "best-mean"; }

std::optional<ExploitRule> parse_exploit_rule(std::string_view name) {
  for (ExploitRule r : {ExploitRule::tender, ExploitRule::best_mean})
    if (iequals(name, exploit_rule_name(r))) return r;
  return std::nullopt;
}

std::optional<size_t> adjudicate(std::span<const Offer> offers, const Ledger& ledger, ExploitRule rule) {
  std::optional<size_t> best;
  double best_key = 0, best_mean = 0;
  for (size_t i = 0; i < offers.size(); ++i) {
    const Offer& o = offers[i];
    const Belief* b = belief_of(ledger, o.seller);
    if (!b || !std::isfinite(o.value)) continue;
    // Lower key wins; then the larger mean; then the smaller name; then the earlier offer.
    double key = rule == ExploitRule::tender ? std::abs(o.value - b->mean) : -b->mean;
    bool better = !best || key < best_key ||
                  (key == best_key && (b->mean > best_mean ||
                                       (b->mean == best_mean && o.seller < offers[*best].seller)));
    if (better) {
      best = i;
      best_key = key;
      best_mean = b->mean;
    }
  }
  return best;
}

PartnerChoice choose_partners(Strategy strategy, std::span<const Offer> offers, const Ledger& ledger,
                              double epsilon, ExploitRule rule, Rng& rng) {
  PartnerChoice c;
  if (strategy == Strategy::central) return c;
  std::set<std::string> distinct;
  for (const Offer& o : offers) distinct.insert(o.seller);
  std::vector<std::string> sellers(distinct.begin(), distinct.end());
  if (strategy == Strategy::all) {
    c.partners = std::move(sellers);
    return c;
  }
  const double u = rng.uniform();
  if (sellers.empty()) return c;
  const size_t n = sellers.size();
  auto random = [&](double x) {
    c.partners = {sellers[pick(x, n)]};
    c.explored = true;
  };
  auto exploit = [&](double x_if_random) {
    if (auto i = adjudicate(offers, ledger, rule)) c.partners = {offers[*i].seller};
    else random(x_if_random);
  };
  switch (strategy) {
    case Strategy::explore: random(u); break;
    case Strategy::exploit: exploit(u); break;
    case Strategy::explore_exploit: {
      const double eps = std::isnan(epsilon) ? 0.0 : std::clamp(epsilon, 0.0, 1.0);
      if (u < eps) random(u / eps);
      else exploit(eps < 1 ? (u - eps) / (1 - eps) : 0.0);
      break;
    }
    default: break;
  }
  return c;
}

}  // namespace xmap
