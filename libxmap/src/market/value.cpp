#include "xmap/market/value.h"

#include <cmath>

#include "xmap/storage/derive.h"

namespace xmap {
namespace {

double sane(double v) { return std::isfinite(v) && v > 0 ? v : 0.0; }

}  // namespace

double node_value(const Node& n, Choice c, uint64_t visits) {
  if (c == Choice::memory) return static_cast<double>(visits);
  return sane(intrinsic_value(n, c));
}

Price price_of(std::span<const double> values) {
  Price p;
  p.nodes = values.size();
  if (values.empty()) return p;
  double sum = 0;
  for (double v : values) sum += sane(v);
  p.value = sum / static_cast<double>(values.size());
  return p;
}

}  // namespace xmap
