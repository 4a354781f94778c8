// What a robot knows of the data market (Sections V-B and VI-B of the paper): its trust in
// each seller, the record M_j of every measured trade, what it bought (A) and what it sold
// (S). A plain value: the library never stores it; the caller persists serialize()'s text
// (one canonical JSON document) and reads it back with parse().
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "xmap/model/uuid.h"
#include "xmap/status.h"

namespace xmap {

// A running mean and variance of a seller's measured prices, M_j ~ N(μ_j, σ_j).
//
// The paper's recursion μ_k = μ_{k-1} + (m_k − μ_{k-1})/|M_j| and
// σ_k = σ_{k-1} + (m_k − μ_{k-1})(m_k − μ_k) is exactly Welford's algorithm: its σ is
// Welford's M2, the sum of squared deviations from the mean, not a variance. So `m2` holds
// that sum and variance() is the sample variance m2 / (count − 1) (0 below two observations).
// M2 never decreases, so it is ≥ 0; after one observation it is exactly 0.
struct Belief {
  uint64_t count = 0;
  double mean = 0;  // E[m_j]: the mean of every observation so far
  double m2 = 0;

  // One observation. `m` must be finite (Ledger::record_purchase sees to it).
  void observe(double m);
  double variance() const;
  bool operator==(const Belief&) const = default;
};

// One measured trade, m_{j,k} = (P_{j,k}, m_{j,k}) of Section VI-B.
struct Measurement {
  uint64_t trade = 0;    // the caller's trade number (its trading opportunity k)
  std::string seller;    // j
  std::string product;   // empty when the whole map was bought
  double value = 0;      // the packet's price m_{j,k} (price_of)
  std::vector<Uuid> nodes;  // the nodes of P_{j,k}, identifiers only
  bool operator==(const Measurement&) const = default;
};

// The market state of one robot. Seller, buyer and product names are UTF-8 text (agent names
// and the codec's product labels are); anything else makes serialize() write text that
// parse() rejects.
class Ledger {
 public:
  static constexpr size_t kDefaultMaxRecord = 10000;
  // Prices beyond ±kMaxValue are recorded as ±kMaxValue, so that M2, a sum of squares over
  // up to 2^64 observations, stays finite and the ledger serialisable. No γ comes near it.
  static constexpr double kMaxValue = 1e100;

  // Trust per seller, over all of its products.
  std::map<std::string, Belief> beliefs;
  // Trust per (product, seller), from purchases of a named product.
  std::map<std::pair<std::string, std::string>, Belief> product_beliefs;
  // M_j for every j, oldest first, at most max_record entries: older ones are dropped
  // (the beliefs above still summarise them).
  std::vector<Measurement> record;
  size_t max_record = kDefaultMaxRecord;
  // Purchases A: product -> foreign node ids bought ("*" for whole-map purchases).
  std::map<std::string, std::set<Uuid>> purchased;
  // Sales S: product -> own node ids sold ("*" for whole-map sales); never a purchased node.
  std::map<std::string, std::set<Uuid>> sold;
  // Buyer -> number of sales to it.
  std::map<std::string, uint64_t> sales_to;
  // Trading opportunities taken so far (purchases recorded).
  uint64_t trades = 0;

  // Records a purchase: appends `m` to the record (dropping the oldest beyond max_record),
  // observes m.value in beliefs[m.seller] and, when m.product is not empty, in
  // product_beliefs[{m.product, m.seller}], adds m.nodes to purchased[m.product or "*"] and
  // counts one trade. A NaN or infinite value is recorded as 0 (price_of never makes one),
  // a finite one clamped to ±kMaxValue.
  void record_purchase(const Measurement& m);
  // Records a sale of `nodes` of `product` ("" for the whole map, kept as "*") to `buyer`:
  // counts one sale to the buyer and adds to sold[product] every node that is in no purchased
  // set, since reselling foreign content says nothing of trust in our own (Section VI-B).
  void record_sale(const std::string& buyer, const std::string& product, std::span<const Uuid> nodes);

  // The canonical text: one line of JSON and a newline, object keys in byte order, no
  // whitespace, integers in decimal, reals as printf's "%.17g" (which strtod reads back to
  // the same bits; -0 is written as 0), UUIDs in Uuid::to_string form, "version": 1.
  // The same ledger always gives the same bytes.
  std::string serialize() const;
  // Reads serialize()'s format. Strict: invalid naming the field on malformed JSON, a
  // duplicate, missing or unknown key, a wrong type, a negative or fractional count, a NaN,
  // a negative m2, a mean or record value beyond ±kMaxValue, a belief whose mean or m2 could
  // not follow from its count, a bad or repeated UUID, an empty product in product_beliefs, a
  // record longer than max_record, or a version other than 1. (A number too large for a
  // double is reported by the JSON reader, quoting the number rather than the field.)
  static Result<Ledger> parse(std::string_view text);

  bool operator==(const Ledger&) const = default;
};

}  // namespace xmap
