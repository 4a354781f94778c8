// Products for sale (Section VI of the paper): a seller serves, for every product of its
// catalogue, a ref whose commit holds just that product's part of its map, so that a buyer can
// receive one product over any git transport and merge it like any other peer's commit.
//
// A product's state is a sub-state of the seller's: the entries of the product's nodes, closed
// so that it is a state fsck accepts and merging it keeps every robot convergent:
//   - a node's content with its tombstone, match list and path memory;
//   - for a superseded node, its survivor (the supersession record must resolve), and for a
//     node with matches, its partners (match lists are symmetric between nodes whose content
//     the state holds); both transitively;
//   - edges may lead out of the product: a frontier (fsck counts them, they are no problem).
// Product states only grow: a node once in a product stays in it (its deletion tombstone is
// sold with it), so each product's commits form a chain whose first parent is the map's root
// commit, which every robot of a fleet shares. Merging is a union (merge.h), so robots that
// buy products from sellers in any order and any combination end in one state once all of
// them hold everything.
#pragma once

#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "xmap/storage/repository.h"

namespace xmap {

// The ref prefix under which a repository serves its products.
inline constexpr const char* kProductRefs = "refs/xmap/products/";

// "BROAD/03" -> "BROAD%2F03": a product label as one ref component. Letters, digits, '-' and
// '_' stay; every other byte becomes %XX; the empty label (nodes without a product) is "%".
std::string product_ref_component(std::string_view product);
// The inverse; nullopt for a component that product_ref_component cannot have made.
std::optional<std::string> product_from_ref_component(std::string_view component);

// The closed sub-state of `state` holding every id of `seeds` that the state knows (see above),
// written into `batch` on top of the root state `root_state` (format, vocabulary, empty maps).
// `members` receives the ids it holds, `summary` its summary.
Result<Oid> substate(Repository& repo, WriteBatch& batch, const Oid& root_state, const Oid& state,
                     const std::set<Uuid>& seeds, std::set<Uuid>* members = nullptr, Summary* summary = nullptr);

// How a seller assigns its nodes to products: a pure function of node content (the product
// policy P, e.g. the node's street label), so that every robot assigns a node alike.
using ProductOf = std::function<std::optional<std::string>(const Node&)>;

struct PublishedProduct {
  std::string product;
  std::string ref;
  Oid commit, tree;
  size_t nodes = 0;       // live nodes of the product's state
  size_t members = 0;     // ids it holds (live, superseded or deleted)
  bool changed = false;   // this call moved the ref
};

struct PublishOptions {
  std::string prefix = kProductRefs;  // where the refs live (simulations put one per robot)
  Signature author;                   // of the product commits (the agent, the head's time)
};

// Brings the product refs of the repository up to the state of commit `head`: for every product
// of its nodes (by `product_of`; nodes it gives no product to are sold under ""), the closed
// sub-state of the product's nodes and of every id the product held before, committed on top of
// the product's previous commit (or the root commit) when it changed, the ref moved by
// compare-and-swap. Deletion tombstones of ids no product held go under "". Code::
// not_fast_forward when another process moved a product ref meanwhile (call again).
Result<std::vector<PublishedProduct>> publish_products(Repository& repo, const Oid& head, const ProductOf& product_of,
                                                       const PublishOptions& options);

// The products a repository serves under `prefix`, by product label.
Result<std::vector<PublishedProduct>> list_products(const Repository& repo, const std::string& prefix = kProductRefs);

// The first-parent root of `commit`'s history: the map's canonical root commit.
Result<Oid> root_commit(const Repository& repo, const Oid& commit);

}  // namespace xmap
