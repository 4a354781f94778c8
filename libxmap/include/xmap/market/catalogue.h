// The marketplace catalogue (Section VI of the paper): a product policy P cuts the world into
// products (streets, GPS cells, clusters of visual words), a robot itemises its map into wares
// L, tells peers its favourite seller per product (advisories) and its own best-selling
// products (advertisements), and draws up a shopping list before each trade. Pure functions
// of their arguments.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "xmap/market/beliefs.h"
#include "xmap/model/node.h"

namespace xmap {

// A weak localiser: which product a node (or the robot's current frame, serialised as a node)
// belongs to, and which products are next to one another. Implementations must be pure:
// every robot of a fleet holds the same policy and must itemise alike.
class ProductPolicy {
 public:
  virtual ~ProductPolicy() = default;
  // A short name for logs and the CLI ("label", "gps", ...).
  virtual std::string name() const = 0;
  // The node's product; nullopt when the policy cannot place it.
  virtual std::optional<std::string> product(const Node& node) const = 0;
  // The products one hop from `product`, sorted, without `product` itself; empty when the
  // policy knows no neighbours.
  virtual std::vector<std::string> adjacent(const std::string& product) const = 0;
};

// Products are the nodes' own labels (Node::product; the street world labels its nodes
// "STREET/NN", NN the two-digit block number). Adjacency is the topology's entry for the
// product when it has one (sorted, itself removed). Otherwise, for a label "NAME/NN", it is
// NAME/(NN−1) when NN ≥ 1 and NAME/(NN+1) when NN ≤ 98, both two digits: a buyer may not
// know where a street ends, so the next block is always worth asking for. Other labels have
// no neighbours.
std::unique_ptr<ProductPolicy> make_label_policy(std::map<std::string, std::vector<std::string>> topology = {});

// Products are square cells of `cell_metres` (> 0 and finite; otherwise every node is
// unplaced): "gps/X/Y" with X = floor(gps_x / cell), Y = floor(gps_y / cell) from the node's
// "gps_x"/"gps_y" quality figures, nullopt when either is absent, not finite, or beyond
// ±2^53 cells. Adjacency is the 8 surrounding cells.
std::unique_ptr<ProductPolicy> make_gps_policy(double cell_metres);

// The wares L: product -> ids of the nodes in it, sorted, no repeats; nodes the policy cannot
// place are listed under "".
std::map<std::string, std::vector<Uuid>> itemise(std::span<const Node> nodes, const ProductPolicy& policy);

// "My favourite seller of `product`": j* = argmax_j E[m_j] over the ledger's product beliefs.
struct Advisory {
  std::string product, seller;
  double mean = 0;      // E[m_{j*}] for the product
  uint64_t count = 0;   // observations behind it
  bool operator==(const Advisory&) const = default;
};

// One advisory per product with an observed product belief (count > 0), by product name; the
// favourite is the largest mean, ties to the smaller seller name.
std::vector<Advisory> advisories(const Ledger& ledger);

// "One of my best-selling products": |S_p|, the own nodes of p sold so far.
struct Advertisement {
  std::string product;
  uint64_t sold = 0;
  bool operator==(const Advertisement&) const = default;
};

// At most `top` of the ledger's products with sales, by nodes sold descending, then name.
// Whole-map sales ("*") are not a product and are not advertised.
std::vector<Advertisement> advertisements(const Ledger& ledger, size_t top);

// How a robot shops (Section VI-D).
//   current    the product it is in
//   window     that and every product within window_width hops
//   recommend  that, and the best seller of the overall favourite seller for it
enum class Shopping { current, window, recommend };
// "current", "window", "recommend"; parse accepts any letter case.
const char* shopping_name(Shopping s);
std::optional<Shopping> parse_shopping(std::string_view name);

// One line of a shopping list: a product, from a given seller or (nullopt) from whoever the
// tender picks.
struct Want {
  std::string product;
  std::optional<std::string> seller;
  bool operator==(const Want&) const = default;
};

// The shopping list for a robot in product `current`; always begins with {current, nullopt}.
//   current    just that.
//   window     then every product 1..window_width hops away in policy.adjacent()'s graph
//              (breadth first), ordered by hops then name.
//   recommend  then, if the overall favourite seller j of `current` has advertised, j's
//              best-selling product (most sold, then smaller name) from j. The favourite is a
//              vote: the ledger's own advisory for `current` and each peer advisory for it
//              count one vote for its seller; most votes wins, then the highest mean among
//              that seller's votes, then the smaller name. No votes, or a favourite without
//              advertisements in `peer_ads` (seller -> its ads), adds nothing.
// No product appears twice with the same seller.
std::vector<Want> shopping_list(Shopping shopping, const std::string& current, const ProductPolicy& policy,
                                uint32_t window_width, std::span<const Advisory> peer_advisories,
                                const std::map<std::string, std::vector<Advertisement>>& peer_ads,
                                const Ledger& ledger);

}  // namespace xmap
