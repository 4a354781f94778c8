#include "market.h"

#include <fcntl.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <tuple>

#include <charconv>
#include <cmath>

#include "signing.h"
#include "transfer.h"
#include "vision.h"
#include "xmap/merge/fetch.h"
#include "xmap/model/codec.h"
#include "xmap/net/json.h"
#include "xmap/storage/document.h"
#include "xmap/vision/products.h"

namespace xmap::cli {
namespace {

Status bad(std::string_view what, const Status& s) { return Error(Code::invalid, "{}: {}", what, s.message()); }

Result<Oid> get_oid(const nlohmann::json& j, const char* key) {
  XMAP_ASSIGN(std::string hex, net::get_string(j, key, 40));
  auto oid = Oid::parse(hex);
  if (!oid || hex.size() != 40) return Error(Code::invalid, "'{}' is not a commit id", key);
  return *oid;
}

Result<const nlohmann::json*> get_array(const nlohmann::json& j, const char* key, size_t max) {
  if (!j.is_object() || !j.contains(key) || !j[key].is_array())
    return Error(Code::invalid, "'{}' is missing or not an array", key);
  if (j[key].size() > max) return Error(Code::invalid, "'{}' has more than {} entries", key, max);
  return &j[key];
}

Result<nlohmann::json> get_json(net::Client& client, const char* path) {
  XMAP_ASSIGN(net::Reply r, client.get(path));
  return net::parse_json(r.body);
}

}  // namespace

Result<StoredLedger> load_ledger(const Repository& repo, const std::string& ref) {
  XMAP_ASSIGN(Document doc, read_document(repo, ref, kLedgerFile));
  StoredLedger out;
  out.commit = doc.commit;
  if (!doc.commit) return out;
  auto parsed = Ledger::parse(doc.text);
  if (!parsed.ok())
    return Error(Code::corruption, "{}:{}: {}", ref, kLedgerFile, parsed.status().message());
  out.ledger = std::move(parsed).value();
  return out;
}

Status journal_sale(const Repository& repo, const std::string& buyer, const std::string& product,
                    const std::vector<Uuid>& nodes) {
  nlohmann::json ids = nlohmann::json::array();
  for (const Uuid& id : nodes) ids.push_back(id.to_string());
  std::string line = nlohmann::json{{"buyer", buyer}, {"product", product}, {"nodes", ids}}.dump() + "\n";
  std::string path = (std::filesystem::path(repo.git_dir()) / kReceiptJournal).string();
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) return Error(Code::io, "unable to open '{}': {}", path, std::strerror(errno));
  ssize_t n = ::write(fd, line.data(), line.size());
  int e = errno;
  bool synced = n == ssize_t(line.size()) && ::fsync(fd) == 0;
  ::close(fd);
  if (!synced) return Error(Code::io, "unable to write '{}': {}", path, std::strerror(e));
  return Status::Ok();
}

// Books the journal into the ledger: renamed aside first, so that a crash between booking and
// removal books nothing twice (the aside file is booked again only when the ledger write failed).
Status book_sales(Repository& repo, const std::string& journal_dir, const std::string& agent, int64_t time) {
  namespace fs = std::filesystem;
  fs::path journal = fs::path(journal_dir) / kReceiptJournal;
  fs::path booking = journal;
  booking += ".booking";
  std::error_code ec;
  if (!fs::exists(booking, ec)) {
    if (!fs::exists(journal, ec)) return Status::Ok();
    fs::rename(journal, booking, ec);
    if (ec) return Error(Code::io, "unable to move '{}' aside: {}", journal.string(), ec.message());
  }
  XMAP_ASSIGN(std::string text, read_file(booking.string(), size_t{1} << 30));
  struct Sale {
    std::string buyer, product;
    std::vector<Uuid> nodes;
    bool operator<(const Sale& o) const { return std::tie(buyer, product, nodes) < std::tie(o.buyer, o.product, o.nodes); }
  };
  std::vector<Sale> sales;
  std::istringstream in(text);
  std::string line;
  size_t no = 0;
  while (std::getline(in, line)) {
    ++no;
    if (line.empty()) continue;
    auto j = net::parse_json(line);
    Sale sale;
    auto bad_line = [&] { return Error(Code::corruption, "{}:{}: not a sale", booking.string(), no); };
    if (!j.ok()) return bad_line();
    auto buyer = net::get_string(*j, "buyer", 64);
    auto product = net::get_string(*j, "product", 256);
    if (!buyer.ok() || !product.ok() || !j->contains("nodes") || !(*j)["nodes"].is_array()) return bad_line();
    sale.buyer = *buyer;
    sale.product = *product;
    for (const auto& v : (*j)["nodes"]) {
      if (!v.is_string()) return bad_line();
      auto id = Uuid::parse(v.get<std::string>());
      if (!id) return bad_line();
      sale.nodes.push_back(*id);
    }
    sales.push_back(std::move(sale));
  }
  std::sort(sales.begin(), sales.end());
  if (!sales.empty()) {
    Signature who{agent, agent + "@xmap", time, 0};
    XMAP_ASSIGN(Ledger l, update_ledger(repo, who, fmt::format("booked {} sales", sales.size()), [&](Ledger& ledger) {
                  for (const Sale& s : sales) ledger.record_sale(s.buyer, s.product, s.nodes);
                  return Status::Ok();
                }));
    (void)l;
  }
  fs::remove(booking, ec);
  return Status::Ok();
}

Result<Published> publish_for_serving(Repository& repo, const ProductPolicy& policy, const std::string& agent) {
  Published p;
  XMAP_ASSIGN(p.head, repo.head());
  XMAP_ASSIGN(CommitInfo info, repo.read_commit(p.head));
  XMAP_TRY(book_sales(repo, repo.git_dir(), agent, info.committer.time));
  XMAP_ASSIGN(p.ledger, repo.read_ref(kLedgerRef));
  XMAP_ASSIGN(auto old_head, repo.read_ref(kPublishedHeadRef));
  if (old_head != p.head) XMAP_TRY(repo.update_ref(kPublishedHeadRef, old_head, p.head, "market: publish"));
  XMAP_ASSIGN(auto old_ledger, repo.read_ref(kPublishedLedgerRef));
  if (old_ledger != p.ledger) {
    if (p.ledger) {
      XMAP_TRY(repo.update_ref(kPublishedLedgerRef, old_ledger, *p.ledger, "market: publish"));
    } else {  // ledgers are never deleted by xmap
      return Error(Code::corruption, "'{}' is gone, yet '{}' points at {}", kLedgerRef, kPublishedLedgerRef,
                   old_ledger->short_hex());
    }
  }
  XMAP_ASSIGN(Catalogue c, own_catalogue(repo, policy, agent, p.head));
  (void)c;
  return p;
}

Result<Ledger> update_ledger(Repository& repo, const Signature& who, std::string_view what,
                             const std::function<Status(Ledger&)>& change) {
  for (int attempt = 0;; ++attempt) {
    XMAP_ASSIGN(StoredLedger stored, load_ledger(repo));
    XMAP_TRY(change(stored.ledger));
    auto w = write_document(repo, kLedgerRef, kLedgerFile, stored.ledger.serialize(), stored.commit, who,
                            fmt::format("Ledger: {}\n\nXmap-Agent: {}\n", what, who.name));
    if (w.ok()) return stored.ledger;
    if ((w.status().code() != Code::not_fast_forward && w.status().code() != Code::locked) || attempt >= 20)
      return w.status();
  }
}

Result<std::unique_ptr<ProductPolicy>> repo_product_policy(const Repository& repo) {
  std::string name = repo.config_string("xmap.market.policy");
  if (name.empty() || name == "label") return make_label_policy();
  if (name == "gps") {
    std::string cell = repo.config_string("xmap.market.cell");
    double metres = 50;
    if (!cell.empty()) {
      char* end = nullptr;
      metres = std::strtod(cell.c_str(), &end);
      if (*end || !std::isfinite(metres) || metres <= 0)
        return Error(Code::invalid, "xmap.market.cell '{}' is not a positive number of metres", cell);
    }
    return make_gps_policy(metres);
  }
  if (name == "words") {
    std::string level = repo.config_string("xmap.market.level");
    uint32_t l = 2;
    if (!level.empty()) {
      auto [p, ec] = std::from_chars(level.data(), level.data() + level.size(), l);
      if (ec != std::errc() || p != level.data() + level.size() || l < 1)
        return Error(Code::invalid, "xmap.market.level '{}' is not a level of the vocabulary", level);
    }
    XMAP_ASSIGN(auto vocab, repo_vocabulary(repo));
    if (l >= vocab->levels())
      return Error(Code::invalid, "xmap.market.level {} is not below the vocabulary's {} levels", l, vocab->levels());
    return vision::make_words_policy(vocab, l);
  }
  return Error(Code::invalid, "xmap.market.policy '{}' is not label, gps or words", name);
}

ProductOf product_function(const ProductPolicy& policy) {
  return [&policy](const Node& n) { return policy.product(n); };
}

Result<PeerAddress> parse_peer(std::string_view text) {
  PeerAddress a;
  a.text = std::string(text);
  std::string_view s = text;
  if (s.rfind("http://", 0) == 0) s.remove_prefix(7);
  if (!s.empty() && s.back() == '/') s.remove_suffix(1);
  size_t colon = s.rfind(':');
  if (colon == std::string_view::npos || colon == 0)
    return Error(Code::invalid, "'{}' is not a market address (HOST:PORT or http://HOST:PORT)", text);
  std::string_view host = s.substr(0, colon), port = s.substr(colon + 1);
  unsigned value = 0;
  auto [p, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
  if (ec != std::errc() || p != port.data() + port.size() || value == 0 || value > 65535)
    return Error(Code::invalid, "'{}' has no valid port", text);
  for (char c : host)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '[' || c == ']' || c == ':'))
      return Error(Code::invalid, "'{}' has no valid host", text);
  a.host = std::string(host);
  a.port = static_cast<uint16_t>(value);
  return a;
}

net::Limits client_limits(int timeout_ms) {
  net::Limits l;
  l.max_response_bytes = kMaxJsonReply;
  l.connect_timeout = std::chrono::milliseconds(timeout_ms);
  l.read_timeout = std::chrono::milliseconds(timeout_ms);
  l.write_timeout = std::chrono::milliseconds(timeout_ms);
  return l;
}

Result<Hello> get_hello(net::Client& client) {
  XMAP_ASSIGN(nlohmann::json j, get_json(client, kPathHello));
  Hello h;
  XMAP_ASSIGN(std::string protocol, net::get_string(j, "protocol", 64));
  if (protocol != kProtocol) return Error(Code::invalid, "the peer speaks '{}', not {}", protocol, kProtocol);
  XMAP_ASSIGN(h.agent, net::get_string(j, "agent", 64));
  if (!valid_agent_name(h.agent)) return Error(Code::invalid, "the peer's agent name '{}' is not valid", h.agent);
  XMAP_ASSIGN(h.git, net::get_string(j, "git", 1024));
  XMAP_ASSIGN(h.head, net::get_string(j, "head", 40));
  if (j.contains("ref")) {
    XMAP_ASSIGN(h.ref, net::get_string(j, "ref", 256));
    if (h.ref.rfind("refs/", 0) != 0 || h.ref.find("..") != std::string::npos)
      return Error(Code::invalid, "the peer's ref '{}' is not a ref under refs/", net::printable(h.ref));
  }
  XMAP_ASSIGN(std::string format, net::get_string(j, "format", 4096));
  auto f = Format::parse(format);
  if (!f.ok()) return bad("the peer's format", f.status());
  h.format = *f;
  return h;
}

Status check_peer_format(const Repository& repo, const Hello& hello) {
  if (hello.format == repo.format()) return Status::Ok();
  return Error(Code::invalid, "{} keeps a map of another format (choice {}, vocabulary {}): it cannot be merged here",
               hello.agent, choice_name(hello.format.choice),
               hello.format.vocabulary ? hello.format.vocabulary->short_hex() : "none");
}

nlohmann::json catalogue_json(const Catalogue& c) {
  nlohmann::json items = nlohmann::json::array();
  for (const CatalogueItem& i : c.items)
    items.push_back({{"product", i.product}, {"ref", i.ref}, {"commit", i.commit.hex()}, {"nodes", i.nodes},
                     {"adjacent", i.adjacent}});
  return {{"agent", c.agent}, {"policy", c.policy}, {"products", items}};
}

Result<Catalogue> parse_catalogue_reply(const nlohmann::json& j) {
  Catalogue c;
  XMAP_ASSIGN(c.agent, net::get_string(j, "agent", 64));
  XMAP_ASSIGN(c.policy, net::get_string(j, "policy", 64));
  XMAP_ASSIGN(const nlohmann::json* items, get_array(j, "products", 100000));
  for (const nlohmann::json& i : *items) {
    CatalogueItem it;
    XMAP_ASSIGN(it.product, net::get_string(i, "product", 1024));
    XMAP_ASSIGN(it.ref, net::get_string(i, "ref", 4096));
    if (it.ref != std::string(kProductRefs) + product_ref_component(it.product))
      return Error(Code::invalid, "product '{}' is served at '{}', not where xmap serves it", it.product, it.ref);
    XMAP_ASSIGN(it.commit, get_oid(i, "commit"));
    XMAP_ASSIGN(uint64_t nodes, net::get_uint(i, "nodes"));
    it.nodes = nodes;
    XMAP_ASSIGN(const nlohmann::json* adj, get_array(i, "adjacent", 1000));
    for (const nlohmann::json& a : *adj) {
      if (!a.is_string() || a.get_ref<const std::string&>().size() > 1024)
        return Error(Code::invalid, "an adjacent product of '{}' is not a label", it.product);
      it.adjacent.push_back(a.get<std::string>());
    }
    c.items.push_back(std::move(it));
  }
  return c;
}

Result<Catalogue> get_catalogue(net::Client& client) {
  XMAP_ASSIGN(nlohmann::json j, get_json(client, kPathCatalogue));
  auto c = parse_catalogue_reply(j);
  if (!c.ok()) return bad("the peer's catalogue", c.status());
  return c;
}

Result<Catalogue> own_catalogue(Repository& repo, const ProductPolicy& policy, const std::string& agent) {
  XMAP_ASSIGN(Oid head, repo.head());
  return own_catalogue(repo, policy, agent, head);
}

Result<Catalogue> own_catalogue(Repository& repo, const ProductPolicy& policy, const std::string& agent,
                                const Oid& head) {
  XMAP_ASSIGN(CommitInfo info, repo.read_commit(head));
  PublishOptions o;
  o.author = Signature{agent, agent + "@xmap", info.committer.time, info.committer.offset_minutes};
  XMAP_ASSIGN(auto published, publish_products(repo, head, product_function(policy), o));
  Catalogue c;
  c.agent = agent;
  c.policy = policy.name();
  for (const PublishedProduct& p : published) {
    CatalogueItem it;
    it.product = p.product;
    it.ref = p.ref;
    it.commit = p.commit;
    it.nodes = p.nodes;
    if (!p.product.empty()) it.adjacent = policy.adjacent(p.product);
    c.items.push_back(std::move(it));
  }
  return c;
}

Result<TenderReply> post_tender(net::Client& client, const std::string& sample) {
  XMAP_ASSIGN(net::Reply r, client.post(kPathTender, sample, kSampleType));
  XMAP_ASSIGN(nlohmann::json j, net::parse_json(r.body));
  TenderReply t;
  XMAP_ASSIGN(t.agent, net::get_string(j, "agent", 64));
  XMAP_ASSIGN(t.offer, net::get_number(j, "offer", 0, 1e12));
  XMAP_ASSIGN(uint64_t nodes, net::get_uint(j, "nodes", kMaxSampleNodes));
  XMAP_ASSIGN(uint64_t localised, net::get_uint(j, "localised", kMaxSampleNodes));
  if (j.contains("seconds")) {  // optional: a server answering repeatably leaves it out
    XMAP_ASSIGN(t.seconds, net::get_number(j, "seconds", 0, 1e6));
  }
  t.nodes = nodes;
  t.localised = localised;
  return t;
}

nlohmann::json advisories_json(const std::string& agent, const std::vector<Advisory>& a) {
  nlohmann::json list = nlohmann::json::array();
  for (const Advisory& x : a)
    list.push_back({{"product", x.product}, {"seller", x.seller}, {"mean", x.mean}, {"count", x.count}});
  return {{"agent", agent}, {"advisories", list}};
}

nlohmann::json advertisements_json(const std::string& agent, const std::vector<Advertisement>& a) {
  nlohmann::json list = nlohmann::json::array();
  for (const Advertisement& x : a) list.push_back({{"product", x.product}, {"sold", x.sold}});
  return {{"agent", agent}, {"advertisements", list}};
}

Result<std::vector<Advisory>> get_advisories(net::Client& client) {
  XMAP_ASSIGN(nlohmann::json j, get_json(client, kPathAdvisories));
  XMAP_ASSIGN(const nlohmann::json* list, get_array(j, "advisories", 100000));
  std::vector<Advisory> out;
  for (const nlohmann::json& x : *list) {
    Advisory a;
    XMAP_ASSIGN(a.product, net::get_string(x, "product", 1024));
    XMAP_ASSIGN(a.seller, net::get_string(x, "seller", 64));
    XMAP_ASSIGN(a.mean, net::get_number(x, "mean", 0, 1e12));
    XMAP_ASSIGN(a.count, net::get_uint(x, "count"));
    out.push_back(std::move(a));
  }
  return out;
}

Result<std::vector<Advertisement>> get_advertisements(net::Client& client) {
  XMAP_ASSIGN(nlohmann::json j, get_json(client, kPathAdvertisements));
  XMAP_ASSIGN(const nlohmann::json* list, get_array(j, "advertisements", 100000));
  std::vector<Advertisement> out;
  for (const nlohmann::json& x : *list) {
    Advertisement a;
    XMAP_ASSIGN(a.product, net::get_string(x, "product", 1024));
    XMAP_ASSIGN(a.sold, net::get_uint(x, "sold"));
    out.push_back(std::move(a));
  }
  return out;
}

nlohmann::json receipt_json(const Receipt& r) {
  nlohmann::json nodes = nlohmann::json::array();
  for (const Uuid& id : r.nodes) nodes.push_back(id.to_string());
  return {{"buyer", r.buyer}, {"product", r.product}, {"commit", r.commit.hex()}, {"nodes", nodes}};
}

Result<Receipt> parse_receipt(std::string_view body) {
  XMAP_ASSIGN(nlohmann::json j, net::parse_json(body));
  Receipt r;
  XMAP_ASSIGN(r.buyer, net::get_string(j, "buyer", 64));
  if (!valid_agent_name(r.buyer)) return Error(Code::invalid, "'buyer' is not an agent name");
  XMAP_ASSIGN(r.product, net::get_string(j, "product", 1024));
  XMAP_ASSIGN(r.commit, get_oid(j, "commit"));
  XMAP_ASSIGN(const nlohmann::json* nodes, get_array(j, "nodes", 200000));
  for (const nlohmann::json& n : *nodes) {
    auto id = n.is_string() ? Uuid::parse(n.get_ref<const std::string&>()) : std::nullopt;
    if (!id) return Error(Code::invalid, "'nodes' holds something that is not a UUID");
    r.nodes.push_back(*id);
  }
  return r;
}

Status post_receipt(net::Client& client, const Receipt& r) {
  XMAP_ASSIGN(net::Reply reply, client.post(kPathReceipt, net::dump_json(receipt_json(r)), "application/json"));
  (void)reply;
  return Status::Ok();
}

Result<std::unique_ptr<OfferMaker>> OfferMaker::make(const Repository& repo, const Oid& state) {
  if (!repo.format().vocabulary)
    return Error(Code::invalid, "this map has no place vocabulary: a tender needs the localiser (xmap init --vocabulary)");
  XMAP_ASSIGN(auto loc, repo_localiser(repo, state));
  return std::unique_ptr<OfferMaker>(new OfferMaker(repo, state, std::move(loc)));
}

Result<TenderReply> OfferMaker::measure(const Sample& sample) const {
  TenderReply t;
  std::vector<double> values;
  for (const Node& n : sample.nodes) {
    vision::View view = vision::node_view(n, loc_->vocabulary(), loc_->params());
    vision::Localisation l = loc_->localise(view);
    double v = 0;
    if (l.ok) {
      XMAP_ASSIGN(auto blob, repo_.entry(state_, EntryKind::node, l.node));
      if (blob) {
        XMAP_ASSIGN(Node m, repo_.read_node(*blob));
        XMAP_ASSIGN(v, value_in_state(repo_, state_, m));
        ++t.localised;
      }
    }
    values.push_back(v);
  }
  t.nodes = sample.nodes.size();
  t.offer = price_of(values).value;
  return t;
}

Result<double> value_in_state(const Repository& repo, const Oid& state, const Node& node) {
  uint64_t visits = 0;
  if (repo.format().choice == Choice::memory) {
    XMAP_ASSIGN(auto blob, repo.entry(state, EntryKind::memory, node.id));
    if (blob) {
      XMAP_ASSIGN(PathMemory m, repo.read_memory(*blob));
      visits = m.total();
    }
  }
  return node_value(node, repo.format().choice, visits);
}

Result<std::vector<Uuid>> received_nodes(const Repository& repo, const Oid& before, const Oid& after) {
  std::vector<RawChange> changes;
  XMAP_TRY(repo.diff_states(before, after, changes));
  std::set<Uuid> gained;
  for (const RawChange& c : changes)
    if ((c.kind == EntryKind::node || c.kind == EntryKind::superseded) && c.new_blob && !c.old_blob)
      gained.insert(c.id);
  std::vector<Uuid> out;
  for (const Uuid& id : gained) {
    // A node that moved between nodes/ and superseded/ was held before.
    XMAP_ASSIGN(auto live_before, repo.entry(before, EntryKind::node, id));
    XMAP_ASSIGN(auto kept_before, repo.entry(before, EntryKind::superseded, id));
    if (!live_before && !kept_before) out.push_back(id);
  }
  return out;
}

Result<Price> price_received(const Repository& repo, const Oid& after, const std::vector<Uuid>& nodes) {
  std::vector<double> values;
  for (const Uuid& id : nodes) {
    XMAP_ASSIGN(auto live, repo.entry(after, EntryKind::node, id));
    XMAP_ASSIGN(auto kept, repo.entry(after, EntryKind::superseded, id));
    std::optional<Oid> blob = live ? live : kept;
    if (!blob) continue;
    XMAP_ASSIGN(Node n, repo.read_node(*blob));
    XMAP_ASSIGN(double v, value_in_state(repo, after, n));
    values.push_back(v);
  }
  return price_of(values);
}

double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + double(ts.tv_nsec) * 1e-9;
}


Result<Purchase> buy(Context& ctx, const Hello& seller, const std::optional<CatalogueItem>& item,
                     const PatchOptions& commit) {
  Purchase p;
  p.seller = seller.agent;
  p.product = item ? item->product : "";
  XMAP_ASSIGN(Repository repo, open_repository(ctx));
  XMAP_ASSIGN(Oid head_before, repo.head());
  XMAP_ASSIGN(CommitInfo before, repo.read_commit(head_before));
  // A product's ref, or what the seller published (not its working branch); else its HEAD branch.
  const std::string ref = item ? item->ref : seller.ref;
  FetchOptions fo;
  if (!ref.empty()) fo.refs.push_back(ref);
  XMAP_TRY(add_signature_check(ctx, repo, fo));
  double c0 = process_cpu_seconds();
  auto t0 = std::chrono::steady_clock::now();
  XMAP_ASSIGN(FetchReport f, fetch_verified(repo.git_dir(), repo.format(), seller.git, "", fo));
  p.download_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  p.download_cpu = process_cpu_seconds() - c0;
  p.bytes = f.bytes;
  p.pack_bytes = f.pack_bytes;
  p.objects = f.objects;
  if (!ref.empty()) {
    if (f.branches.empty())
      return item ? Error(Code::not_found, "{} no longer sells '{}'", seller.agent, item->product)
                  : Error(Code::not_found, "{} no longer serves '{}'", seller.agent, seller.ref);
    p.commit = f.branches.front().second;
  } else {
    bool found = false;
    for (const auto& [b, id] : f.branches)
      if (b == f.head_branch) p.commit = id, found = true;
    if (!found) return Error(Code::not_found, "{} serves no branch", seller.agent);
  }
  c0 = process_cpu_seconds();
  t0 = std::chrono::steady_clock::now();
  XMAP_ASSIGN(MergeResult m, merge_fetched(ctx, p.commit, item ? fmt::format("{} {}", seller.agent, item->product)
                                                                 : seller.agent, commit));
  XMAP_ASSIGN(Repository fresh, open_repository(ctx));
  p.merge = m.stats;
  XMAP_ASSIGN(p.nodes, received_nodes(fresh, before.tree, m.head.tree));
  XMAP_ASSIGN(p.price, price_received(fresh, m.head.tree, p.nodes));
  p.merge_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  p.merge_cpu = process_cpu_seconds() - c0;
  return p;
}

Result<MergeResult> merge_fetched(Context& ctx, const Oid& theirs, const std::string& name, const PatchOptions& commit) {
  XMAP_ASSIGN(Repository fresh, open_repository(ctx));
  XMAP_ASSIGN(std::unique_ptr<Matcher> matcher, repo_matcher(fresh));
  MergeOptions o;
  o.policy = MergePolicy::match;
  o.commit = commit;
  o.matcher = matcher.get();
  o.theirs_name = name;
  return merge_into_head(fresh, theirs, o);
}

Measurement measurement_of(const Purchase& p, uint64_t trade) {
  Measurement m;
  m.trade = trade;
  m.seller = p.seller;
  m.product = p.product;
  m.value = p.price.value;
  m.nodes = p.nodes;
  return m;
}

nlohmann::json belief_json(const Belief& b) {
  return {{"count", b.count}, {"mean", b.mean}, {"variance", b.variance()}};
}

}  // namespace xmap::cli
