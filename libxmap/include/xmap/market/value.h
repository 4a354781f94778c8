// Pricing data transactions (Section V-A of the paper): the choice policy γ that Γ_M uses to
// pick a surviving node doubles as a node's market value, and a packet's price is the mean
// value of its nodes, m_{j,k} = (1/|P_{j,k}|) Σ_{n ∈ P_{j,k}} γ(n). Pure functions of their
// arguments.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include "xmap/model/node.h"
#include "xmap/storage/repository.h"

namespace xmap {

// γ(n) ≥ 0 under choice `c`. inliers and appearance read the node's "vo_inliers" and
// "appearance" quality figures through intrinsic_value (storage/derive.h), so the market and
// the merge rank a node alike; memory is `visits`, the node's path-memory total, which the
// caller reads from the state (a node alone does not carry it). An absent figure is 0;
// negative, NaN or infinite figures are 0 too, since a price must be a finite value ≥ 0.
double node_value(const Node& n, Choice c, uint64_t visits);

// A packet's normalised, per-node price.
struct Price {
  double value = 0;  // mean of the node values; 0 for an empty packet
  size_t nodes = 0;  // |P|
  bool operator==(const Price&) const = default;
};

// The mean of `values`, summed in order (so the same values give the same bits). Values that
// are NaN, infinite or negative count as 0, as in node_value.
Price price_of(std::span<const double> values);

}  // namespace xmap
