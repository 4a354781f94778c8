// What the market's commands share (serve, market, trade): the ledger kept in the repository,
// the product policy, peers' addresses and the protocol's messages (xmap-protocol(5)).
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common.h"
#include "xmap/market/beliefs.h"
#include "xmap/market/catalogue.h"
#include "xmap/market/sampling.h"
#include "xmap/market/tender.h"
#include "xmap/market/value.h"
#include "xmap/merge/merge.h"
#include "xmap/merge/products.h"
#include "xmap/net/http.h"
#include "xmap/vision/localiser.h"

namespace xmap::cli {

// The protocol's name and the paths of its endpoints (xmap-protocol(5)).
inline constexpr const char* kProtocol = "xmap-market/1";
inline constexpr const char* kPathHello = "/xmap/v1/hello";
inline constexpr const char* kPathCatalogue = "/xmap/v1/catalogue";
inline constexpr const char* kPathTender = "/xmap/v1/tender";
inline constexpr const char* kPathAdvisories = "/xmap/v1/advisories";
inline constexpr const char* kPathAdvertisements = "/xmap/v1/advertisements";
inline constexpr const char* kPathReceipt = "/xmap/v1/receipt";
inline constexpr const char* kSampleType = "application/x-xmap-sample";
// Limits every robot holds to (the server refuses more, the client reads no more).
inline constexpr size_t kMaxSampleBytes = 4u << 20;
inline constexpr size_t kMaxSampleNodes = 4096;
inline constexpr size_t kMaxReceiptBytes = 8u << 20;  // a receipt names at most ~200k nodes
inline constexpr size_t kMaxJsonReply = 4u << 20;

// The market ledger of a robot: refs/xmap/market/ledger, blob ledger.json (document.h).
inline constexpr const char* kLedgerRef = "refs/xmap/market/ledger";
inline constexpr const char* kLedgerFile = "ledger.json";

// What `xmap market publish` froze for `xmap serve --published`: the map's commit and the
// ledger's. A fleet publishes at a barrier, so that every buyer of a round sees the same
// seller whatever the order of the round's trades (the seller's own trades move only its
// branch).
inline constexpr const char* kPublishedHeadRef = "refs/xmap/market/published/head";
inline constexpr const char* kPublishedLedgerRef = "refs/xmap/market/published/ledger";

struct Published {
  Oid head;
  std::optional<Oid> ledger;  // nullopt: no ledger yet (the ref is then absent)
};
// Sales told while serving what was published are not written into the ledger at once (that
// would make a round's outcome depend on the order its trades ran in): xmap serve --published
// appends them to this journal in the git directory, and the next publication books them.
inline constexpr const char* kReceiptJournal = "xmap-receipts.jsonl";
// Appends one sale (buyer, product, nodes) to the journal, fsynced.
Status journal_sale(const Repository& repo, const std::string& buyer, const std::string& product,
                    const std::vector<Uuid>& nodes);

// Books the sales journalled in `journal_dir` (a git directory) into the ledger of `repo`, in a
// fixed order; `time` is the ledger commit's.
Status book_sales(Repository& repo, const std::string& journal_dir, const std::string& agent, int64_t time);

// Books the journalled sales into the ledger (in a fixed order), points the published refs at
// HEAD and at the ledger, each by compare-and-swap, and publishes HEAD's products.
Result<Published> publish_for_serving(Repository& repo, const ProductPolicy& policy, const std::string& agent);

struct StoredLedger {
  Ledger ledger;
  std::optional<Oid> commit;  // nullopt: no ledger yet
};
// The ledger under `ref` (kLedgerRef, or kPublishedLedgerRef for what was published).
Result<StoredLedger> load_ledger(const Repository& repo, const std::string& ref = kLedgerRef);
// Reads the ledger, applies `change` and writes it back; when another process (xmap serve
// recording a sale, say) wrote it meanwhile, reads again and re-applies, up to 20 times.
// Returns the ledger as written.
Result<Ledger> update_ledger(Repository& repo, const Signature& who, std::string_view what,
                             const std::function<Status(Ledger&)>& change);

// The product policy of this robot: git config xmap.market.policy = label (default) | gps |
// words, with xmap.market.cell (metres, gps; default 50) and xmap.market.level (words; default 2).
Result<std::unique_ptr<ProductPolicy>> repo_product_policy(const Repository& repo);
// The policy's product of a node, as publish_products wants it.
ProductOf product_function(const ProductPolicy& policy);

// A peer's market endpoint: "HOST:PORT" or "http://HOST:PORT" (a trailing "/" allowed).
struct PeerAddress {
  std::string host;
  uint16_t port = 0;
  std::string text;  // as given
};
Result<PeerAddress> parse_peer(std::string_view text);
net::Limits client_limits(int timeout_ms);

// GET /xmap/v1/hello.
struct Hello {
  std::string agent;
  std::string git;   // the URL its repository is served at (git://...)
  std::string head;  // the commit it serves (its branch's, or what it published)
  std::string ref;   // the ref whose tip that is, to fetch the whole map; empty: its HEAD branch
  Format format;     // choice, features and vocabulary of its map
};
Result<Hello> get_hello(net::Client& client);
// Refuses a peer whose map another robot of this fleet could not merge (another format).
Status check_peer_format(const Repository& repo, const Hello& hello);

// GET /xmap/v1/catalogue: the products a peer sells.
struct CatalogueItem {
  std::string product, ref;
  Oid commit;
  size_t nodes = 0;
  std::vector<std::string> adjacent;
};
struct Catalogue {
  std::string agent, policy;
  std::vector<CatalogueItem> items;
};
nlohmann::json catalogue_json(const Catalogue& c);
Result<Catalogue> parse_catalogue_reply(const nlohmann::json& j);
Result<Catalogue> get_catalogue(net::Client& client);
// This robot's own catalogue: publishes its products first (publish_products).
Result<Catalogue> own_catalogue(Repository& repo, const ProductPolicy& policy, const std::string& agent);
// The same for the state at commit `head` (what it serves).
Result<Catalogue> own_catalogue(Repository& repo, const ProductPolicy& policy, const std::string& agent,
                                const Oid& head);

// POST /xmap/v1/tender: a seller's offer m'_j for a sample.
struct TenderReply {
  std::string agent;
  double offer = 0;
  size_t nodes = 0, localised = 0;
  double seconds = 0;
};
Result<TenderReply> post_tender(net::Client& client, const std::string& sample);

// GET /xmap/v1/advisories and /xmap/v1/advertisements.
nlohmann::json advisories_json(const std::string& agent, const std::vector<Advisory>& a);
nlohmann::json advertisements_json(const std::string& agent, const std::vector<Advertisement>& a);
Result<std::vector<Advisory>> get_advisories(net::Client& client);
Result<std::vector<Advertisement>> get_advertisements(net::Client& client);

// POST /xmap/v1/receipt: tells a seller what it sold (its sales S).
struct Receipt {
  std::string buyer, product;  // product "" for the whole map
  Oid commit;                  // the commit bought
  std::vector<Uuid> nodes;     // the nodes received
};
nlohmann::json receipt_json(const Receipt& r);
Result<Receipt> parse_receipt(std::string_view body);
Status post_receipt(net::Client& client, const Receipt& r);

// The market's view of the seller's map for tenders: the localiser over the live nodes, and γ of
// the node a sample node localises at. Measures m'_j = the mean over the sample's nodes of the
// γ of the map node each localises at (0 for a node it cannot localise).
class OfferMaker {
 public:
  static Result<std::unique_ptr<OfferMaker>> make(const Repository& repo, const Oid& state);
  Result<TenderReply> measure(const Sample& sample) const;

 private:
  OfferMaker(const Repository& repo, Oid state, std::unique_ptr<vision::Localiser> loc)
      : repo_(repo), state_(state), loc_(std::move(loc)) {}
  const Repository& repo_;
  Oid state_;
  std::unique_ptr<vision::Localiser> loc_;
};

// γ of a node of `state` under the map's choice policy (path memory read for `memory`).
Result<double> value_in_state(const Repository& repo, const Oid& state, const Node& node);

// The nodes with content in `after` but not in `before`, the packet P_{j,k} a trade received
// (live and superseded; ids sorted).
Result<std::vector<Uuid>> received_nodes(const Repository& repo, const Oid& before, const Oid& after);
// m_{j,k}: the price of those nodes in `after`.
Result<Price> price_received(const Repository& repo, const Oid& after, const std::vector<Uuid>& nodes);

// CPU time of this process so far (CLOCK_PROCESS_CPUTIME_ID), seconds.
double process_cpu_seconds();

// What one purchase cost and brought.
struct Purchase {
  std::string seller, product;  // product "" for the whole map
  Oid commit;                   // what was bought (the product's commit, or the seller's branch)
  std::vector<Uuid> nodes;      // P_{j,k}: the nodes new to this map
  Price price;                  // m_{j,k}
  size_t bytes = 0, objects = 0;  // received over git
  size_t pack_bytes = 0;      // the packs as stored (TransferProgress::pack_bytes)
  double download_seconds = 0, merge_seconds = 0;
  double download_cpu = 0, merge_cpu = 0;
  MergeStats merge;
};

// Buys from `seller` (its hello): the product `item` (its catalogue entry), or with nullopt the
// whole map (its HEAD branch). Fetches over git with every commit verified (fetch.h), merges
// with Γ_M as `xmap pull` does, and prices what came. The repository is reopened inside (the
// fetched packs are new to any open handle); nothing else of the market is written here.
Result<Purchase> buy(Context& ctx, const Hello& seller, const std::optional<CatalogueItem>& item,
                     const PatchOptions& commit);

// Merges commit `theirs`, fetched a moment ago, into the branch with Γ_M and the map's
// localiser, as `xmap pull` does (the repository is reopened: the fetched packs are new).
Result<MergeResult> merge_fetched(Context& ctx, const Oid& theirs, const std::string& name, const PatchOptions& commit);

// The ids of the nodes a purchase received, as Measurement and Receipt want them.
Measurement measurement_of(const Purchase& p, uint64_t trade);

// Belief as JSON: {"count", "mean", "variance"}.
nlohmann::json belief_json(const Belief& b);

}  // namespace xmap::cli
