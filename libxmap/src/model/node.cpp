#include "xmap/model/node.h"

namespace xmap {

const char* edge_kind_name(EdgeKind k) {
  switch (k) {
    case EdgeKind::odometry: return "odometry";
    case EdgeKind::localisation: return "localisation";
    case EdgeKind::merge: return "merge";
  }
  return "unknown";
}

std::optional<EdgeKind> parse_edge_kind(std::string_view name) {
  if (name == "odometry") return EdgeKind::odometry;
  if (name == "localisation") return EdgeKind::localisation;
  if (name == "merge") return EdgeKind::merge;
  return std::nullopt;
}

}  // namespace xmap
