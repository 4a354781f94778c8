// xmap trade: one trading opportunity, end to end (Sections V and VI of the paper). Sample the
// robot's newly recorded content within a byte budget, send it to every seller for a tender,
// choose partners by the strategy, shop (the whole map, or products from a shopping list),
// merge what came with Γ_M, price it, and update the beliefs. CENTRAL instead pulls from and
// pushes to one bare repository behind a git server.
#include <chrono>
#include <thread>

#include "market.h"
#include "signing.h"
#include "transfer.h"
#include "vision.h"
#include "xmap/merge/fetch.h"
#include "xmap/storage/document.h"

namespace xmap::cli {
namespace {

// Where the last trade's sampling stopped: the branch's commit then (refs/xmap/market/cursor).
constexpr const char* kCursorRef = "refs/xmap/market/cursor";
constexpr const char* kCursorFile = "head";

struct TradeArgs {
  std::vector<std::string> peers;
  std::string strategy = "bandit-explore-exploit";
  std::string shopping;  // empty: the whole map
  uint32_t window = 1;
  std::string product;   // the current product, when not the newest own node's
  size_t budget = 64 << 10;
  uint32_t max_features = 0;
  double epsilon = 0.1;
  std::string exploit = "tender";
  uint64_t seed = 0;
  int timeout_ms = 5000;
  std::string agent;
  bool json = false;
};

struct StateCost {
  double seconds = 0, cpu_seconds = 0;
  uint64_t bytes_sent = 0, bytes_received = 0;
  uint64_t pack_bytes = 0;  // the packs git received, as stored: repeatable, unlike the wire bytes
};

class Clock {
 public:
  Clock() : wall_(std::chrono::steady_clock::now()), cpu_(process_cpu_seconds()) {}
  void add_to(StateCost& c) const {
    c.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_).count();
    c.cpu_seconds += process_cpu_seconds() - cpu_;
  }

 private:
  std::chrono::steady_clock::time_point wall_;
  double cpu_;
};

nlohmann::json cost_json(const StateCost& c) {
  return {{"seconds", c.seconds}, {"cpu_seconds", c.cpu_seconds}, {"bytes_sent", c.bytes_sent},
          {"bytes_received", c.bytes_received}, {"pack_bytes", c.pack_bytes}};
}

struct Seller {
  PeerAddress address;
  Hello hello;
  std::optional<TenderReply> offer;
  std::string refusal;  // why it dropped out
  uint64_t sent = 0, received = 0;
};

// The robot's own nodes recorded since the last trade (all of them the first time), newest
// last; when it recorded nothing since, its newest own nodes, so that a tender still measures.
Result<std::vector<Node>> recent_own_nodes(const Repository& repo, const Oid& state, const std::string& agent,
                                           std::optional<Oid> since_state) {
  std::vector<Node> fresh, all;
  std::set<Uuid> changed;
  if (since_state) {
    std::vector<RawChange> changes;
    XMAP_TRY(repo.diff_states(*since_state, state, changes));
    for (const RawChange& c : changes)
      if (c.kind == EntryKind::node && c.new_blob && !c.old_blob) changed.insert(c.id);
  }
  XMAP_TRY(repo.for_each(state, EntryKind::node, [&](const Uuid& id, const Oid& blob) -> Status {
    XMAP_ASSIGN(Node n, repo.read_node(blob));
    if (n.agent != agent) return Status::Ok();
    if (!since_state || changed.count(id)) fresh.push_back(n);
    all.push_back(std::move(n));
    return Status::Ok();
  }));
  std::vector<Node>& out = fresh.empty() ? all : fresh;
  std::stable_sort(out.begin(), out.end(),
                   [](const Node& a, const Node& b) { return a.time.value_or(0) < b.time.value_or(0); });
  return std::move(out);
}

// The current product: --product, else the policy's product of the newest own node.
std::optional<std::string> current_product(const TradeArgs& a, const ProductPolicy& policy,
                                           const std::vector<Node>& recent) {
  if (!a.product.empty()) return a.product;
  for (auto it = recent.rbegin(); it != recent.rend(); ++it)
    if (auto p = policy.product(*it)) return p;
  return std::nullopt;
}

int run_central(Context& ctx, const TradeArgs& a);

int run_trade(Context& ctx, const TradeArgs& a) {
  auto strategy = parse_strategy(a.strategy);
  if (!strategy)
    return report(ctx, Error(Code::invalid, "unknown strategy '{}' (all, bandit-explore, bandit-exploit, "
                                            "bandit-explore-exploit, central)", a.strategy));
  if (*strategy == Strategy::central) return run_central(ctx, a);
  auto rule = parse_exploit_rule(a.exploit);
  if (!rule) return report(ctx, Error(Code::invalid, "unknown exploit rule '{}' (tender, best-mean)", a.exploit));
  std::optional<Shopping> shopping;
  if (!a.shopping.empty()) {
    shopping = parse_shopping(a.shopping);
    if (!shopping)
      return report(ctx, Error(Code::invalid, "unknown shopping list '{}' (current, window, recommend)", a.shopping));
  }
  if (!(a.epsilon >= 0 && a.epsilon <= 1)) return report(ctx, Error(Code::invalid, "--epsilon must be in [0, 1]"));
  if (a.timeout_ms <= 0) return report(ctx, Error(Code::invalid, "--timeout must be positive"));
  std::vector<Seller> sellers;
  for (const std::string& p : a.peers) {
    XMAP_ASSIGN_OR_REPORT(PeerAddress addr, parse_peer(p));
    Seller s;
    s.address = addr;
    sellers.push_back(std::move(s));
  }

  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(PatchOptions commit, patch_options(ctx, repo, a.agent, ""));
  const std::string agent = commit.agent;
  XMAP_ASSIGN_OR_REPORT(auto policy, repo_product_policy(repo));
  XMAP_ASSIGN_OR_REPORT(StoredLedger stored, load_ledger(repo));
  const Ledger before = stored.ledger;
  const uint64_t trade = before.trades;
  std::map<std::string, StateCost> costs;
  net::Limits limits = client_limits(a.timeout_ms);

  // Sampling.
  Clock sampling;
  XMAP_ASSIGN_OR_REPORT(Oid head, repo.head());
  XMAP_ASSIGN_OR_REPORT(CommitInfo head_info, repo.read_commit(head));
  XMAP_ASSIGN_OR_REPORT(Document cursor, read_document(repo, kCursorRef, kCursorFile));
  std::optional<Oid> since;
  if (cursor.commit) {
    auto c = Oid::parse(cursor.text.substr(0, 40));
    if (c) {
      auto info = repo.read_commit(*c);
      if (info.ok()) since = info->tree;
    }
  }
  XMAP_ASSIGN_OR_REPORT(std::vector<Node> recent, recent_own_nodes(repo, head_info.tree, agent, since));
  std::vector<double> values;
  for (const Node& n : recent) {
    XMAP_ASSIGN_OR_REPORT(double v, value_in_state(repo, head_info.tree, n));
    values.push_back(v);
  }
  size_t overhead = 0;
  for (const Seller& s : sellers)
    overhead = std::max(overhead, net::Client::request_overhead(s.address.host, s.address.port, kPathTender,
                                                                kSampleType, a.budget));
  SampleOptions so;
  so.budget_bytes = a.budget;
  so.overhead_bytes = overhead;
  so.max_features = a.max_features;
  XMAP_ASSIGN_OR_REPORT(Sample sample, make_sample(recent, values, so));
  const std::string sample_bytes = encode_sample(sample);
  sampling.add_to(costs["sampling"]);

  // Tendering: every seller at once, each on its own connection.
  Clock tendering;
  {
    std::vector<std::thread> threads;
    for (Seller& s : sellers)
      threads.emplace_back([&s, &limits, &sample_bytes, &repo] {
        net::Client client(s.address.host, s.address.port, limits);
        auto h = get_hello(client);
        if (!h.ok()) {
          s.refusal = h.status().message();
        } else if (Status f = check_peer_format(repo, *h); !f.ok()) {
          s.refusal = f.message();
        } else {
          s.hello = *h;
          auto t = post_tender(client, sample_bytes);
          if (t.ok()) s.offer = *t;
          else s.refusal = t.status().message();
        }
        s.sent = client.bytes_sent();
        s.received = client.bytes_received();
      });
    for (std::thread& t : threads) t.join();
  }
  std::vector<Offer> offers;
  for (Seller& s : sellers) {
    costs["tendering"].bytes_sent += s.sent;
    costs["tendering"].bytes_received += s.received;
    if (s.offer && s.hello.agent == agent) {
      s.refusal = fmt::format("is this robot ({})", agent);
      s.offer.reset();
    }
    if (!s.offer) {
      // The transport's messages already name host:port.
      std::string where = fmt::format("{}:{}", s.address.host, s.address.port);
      if (s.refusal.rfind(where, 0) == 0) *ctx.err << fmt::format("warning: {}\n", s.refusal);
      else *ctx.err << fmt::format("warning: {}: {}\n", s.address.text, s.refusal);
      continue;
    }
    offers.push_back(Offer{s.hello.agent, s.offer->offer});
  }
  tendering.add_to(costs["tendering"]);
  if (offers.empty()) return report(ctx, Error(Code::invalid, "no seller answered the tender"));

  Rng rng = Rng(seed_from(agent) ^ a.seed).fork(trade);
  PartnerChoice choice = choose_partners(*strategy, offers, before, a.epsilon, *rule, rng);

  // Purchasing: the shopping list from each partner (or the whole map), merged one by one.
  std::vector<Purchase> purchases;
  std::vector<std::pair<std::string, std::string>> refused;  // (seller, why)
  std::optional<std::string> current = current_product(a, *policy, recent);
  std::vector<Want> wants;
  auto seller_named = [&](const std::string& name) -> Seller* {
    for (Seller& s : sellers)
      if (s.offer && s.hello.agent == name) return &s;
    return nullptr;
  };
  if (shopping) {
    if (!current)
      return report(ctx, Error(Code::invalid, "no current product: this robot's nodes have none under the {} policy "
                                              "(give --product)", policy->name()));
    std::vector<Advisory> peer_advisories;
    std::map<std::string, std::vector<Advertisement>> peer_ads;
    if (*shopping == Shopping::recommend) {
      Clock advising;
      for (Seller& s : sellers) {
        if (!s.offer) continue;
        net::Client client(s.address.host, s.address.port, limits);
        auto adv = get_advisories(client);
        if (adv.ok()) peer_advisories.insert(peer_advisories.end(), adv->begin(), adv->end());
        auto ads = get_advertisements(client);
        if (ads.ok()) peer_ads[s.hello.agent] = *ads;
        costs["advising"].bytes_sent += client.bytes_sent();
        costs["advising"].bytes_received += client.bytes_received();
      }
      advising.add_to(costs["advising"]);
    }
    wants = shopping_list(*shopping, *current, *policy, a.window, peer_advisories, peer_ads, before);
  }
  std::vector<Measurement> measured;
  for (const std::string& partner : choice.partners) {
    std::vector<std::optional<Want>> list;
    if (!shopping) list.push_back(std::nullopt);
    for (const Want& w : wants)
      if (!w.seller) list.push_back(w);
    for (const std::optional<Want>& w : list) {
      Seller* s = seller_named(partner);
      if (!s) continue;
      std::optional<CatalogueItem> item;
      if (w) {
        Clock cataloguing;
        net::Client client(s->address.host, s->address.port, limits);
        auto cat = get_catalogue(client);
        costs["tendering"].bytes_sent += client.bytes_sent();
        costs["tendering"].bytes_received += client.bytes_received();
        cataloguing.add_to(costs["tendering"]);
        if (!cat.ok()) {
          refused.emplace_back(partner, cat.status().message());
          continue;
        }
        for (const CatalogueItem& i : cat->items)
          if (i.product == w->product) item = i;
        if (!item) continue;  // out of stock: nothing bought, nothing learnt of the seller
      }
      auto bought = buy(ctx, s->hello, item, commit);
      if (!bought.ok()) {
        refused.emplace_back(partner, bought.status().message());
        continue;
      }
      measured.push_back(measurement_of(*bought, trade));
      purchases.push_back(std::move(bought).value());
    }
  }
  // Recommended products come from the seller the recommendation names.
  for (const Want& w : wants) {
    if (!w.seller) continue;
    Seller* s = seller_named(*w.seller);
    if (!s) continue;
    net::Client client(s->address.host, s->address.port, limits);
    auto cat = get_catalogue(client);
    if (!cat.ok()) continue;
    for (const CatalogueItem& i : cat->items) {
      if (i.product != w.product) continue;
      auto bought = buy(ctx, s->hello, i, commit);
      if (bought.ok()) {
        measured.push_back(measurement_of(*bought, trade));
        purchases.push_back(std::move(bought).value());
      }
    }
  }
  for (const Purchase& p : purchases) {
    costs["downloading"].bytes_received += p.bytes;
    costs["downloading"].pack_bytes += p.pack_bytes;
    costs["downloading"].seconds += p.download_seconds;
    costs["downloading"].cpu_seconds += p.download_cpu;
    costs["merging"].seconds += p.merge_seconds;
    costs["merging"].cpu_seconds += p.merge_cpu;
  }

  // The beliefs, the cursor and the sellers' receipts.
  XMAP_ASSIGN_OR_REPORT(Repository after, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(Oid new_head, after.head());
  Signature who{agent, agent + "@xmap", commit.time, commit.offset_minutes};
  XMAP_ASSIGN_OR_REPORT(Ledger updated, update_ledger(after, who, fmt::format("trade {}", trade), [&](Ledger& l) {
                          if (measured.empty()) ++l.trades;  // an opportunity taken, nothing bought
                          for (const Measurement& m : measured) l.record_purchase(m);
                          // One opportunity, however many purchases it made.
                          if (measured.size() > 1) l.trades -= measured.size() - 1;
                          return Status::Ok();
                        }));
  XMAP_ASSIGN_OR_REPORT(Document cursor_now, read_document(after, kCursorRef, kCursorFile));
  if (auto w = write_document(after, kCursorRef, kCursorFile, new_head.hex() + "\n", cursor_now.commit, who, "Cursor");
      !w.ok())
    return report(ctx, w.status());
  for (const Purchase& p : purchases) {
    Seller* s = seller_named(p.seller);
    if (!s) continue;
    net::Client client(s->address.host, s->address.port, limits);
    Receipt r{agent, p.product, p.commit, p.nodes};
    if (Status st = post_receipt(client, r); !st.ok())
      *ctx.err << fmt::format("warning: {}: receipt refused: {}\n", p.seller, st.message());
    costs["purchasing"].bytes_sent += client.bytes_sent();
    costs["purchasing"].bytes_received += client.bytes_received();
  }
  for (const auto& [seller, why] : refused) *ctx.err << fmt::format("warning: {}: {}\n", seller, why);

  if (a.json) {
    nlohmann::json j;
    j["agent"] = agent;
    j["trade"] = trade;
    j["strategy"] = strategy_name(*strategy);
    j["explored"] = choice.explored;
    j["partners"] = choice.partners;
    j["current_product"] = current ? nlohmann::json(*current) : nlohmann::json(nullptr);
    j["sample"] = {{"nodes", sample.nodes.size()}, {"bytes", sample_bytes.size()}, {"budget", a.budget},
                   {"overhead", overhead}};
    j["offers"] = nlohmann::json::array();
    for (const Seller& s : sellers) {
      if (!s.offer) {
        j["offers"].push_back({{"peer", s.address.text}, {"error", s.refusal}});
        continue;
      }
      j["offers"].push_back({{"peer", s.address.text}, {"seller", s.hello.agent}, {"offer", s.offer->offer},
                             {"localised", s.offer->localised}, {"nodes", s.offer->nodes},
                             {"seconds", s.offer->seconds}, {"bytes_sent", s.sent}, {"bytes_received", s.received}});
    }
    j["wants"] = nlohmann::json::array();
    for (const Want& w : wants)
      j["wants"].push_back({{"product", w.product}, {"seller", w.seller ? nlohmann::json(*w.seller) : nlohmann::json(nullptr)}});
    j["purchases"] = nlohmann::json::array();
    for (const Purchase& p : purchases)
      j["purchases"].push_back({{"seller", p.seller}, {"product", p.product}, {"commit", p.commit.hex()},
                                {"nodes", p.nodes.size()}, {"value", p.price.value}, {"bytes", p.bytes},
                                {"pack_bytes", p.pack_bytes}, {"objects", p.objects}, {"compared_ours", p.merge.compared_ours},
                                {"compared_theirs", p.merge.compared_theirs}, {"candidates", p.merge.candidates},
                                {"matched", p.merge.matched},
                                {"superseded", p.merge.superseded}});
    j["refused"] = nlohmann::json::array();
    for (const auto& [seller, why] : refused) j["refused"].push_back({{"seller", seller}, {"error", why}});
    nlohmann::json beliefs = nlohmann::json::object();
    for (const Offer& o : offers) {
      auto b = before.beliefs.find(o.seller);
      auto n = updated.beliefs.find(o.seller);
      beliefs[o.seller] = {{"before", belief_json(b == before.beliefs.end() ? Belief{} : b->second)},
                           {"after", belief_json(n == updated.beliefs.end() ? Belief{} : n->second)}};
    }
    j["beliefs"] = beliefs;
    nlohmann::json states = nlohmann::json::object();
    for (const auto& [name, c] : costs) states[name] = cost_json(c);
    j["states"] = states;
    j["head"] = new_head.hex();
    *ctx.out << j.dump() << "\n";
  } else {
    *ctx.out << fmt::format("trade {}: {} chose {}{}\n", trade, strategy_name(*strategy),
                            choice.partners.empty() ? "nobody" : fmt::format("{}", fmt::join(choice.partners, ", ")),
                            choice.explored ? " (exploring)" : "");
    for (const Seller& s : sellers)
      if (s.offer)
        *ctx.out << fmt::format("  offer {} {:.4g} ({} of {} sample nodes localised)\n", s.hello.agent, s.offer->offer,
                                s.offer->localised, s.offer->nodes);
    for (const Purchase& p : purchases)
      *ctx.out << fmt::format("  bought {} from {}: {} nodes at {:.4g}, {} bytes\n",
                              p.product.empty() ? "the map" : p.product, p.seller, p.nodes.size(), p.price.value,
                              p.bytes);
  }
  return kExitOk;
}

// CENTRAL: the fleet shares one bare repository behind a git server. Pull its branch, merge,
// and push the result back; when another robot pushed first (not a fast-forward), fetch and
// merge again, up to 20 times.
int run_central(Context& ctx, const TradeArgs& a) {
  if (a.peers.size() != 1)
    return report(ctx, Error(Code::invalid, "the central strategy trades with exactly one server (got {})", a.peers.size()));
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  // A configured remote names the server in merge commits (as pull does): its URL may change
  // between runs (a port), the history should not.
  XMAP_ASSIGN_OR_REPORT(const std::string url, remote_url(repo.git_dir(), a.peers.front()));
  XMAP_ASSIGN_OR_REPORT(const bool configured, is_remote(repo.git_dir(), a.peers.front()));
  XMAP_ASSIGN_OR_REPORT(PatchOptions commit, patch_options(ctx, repo, a.agent, ""));
  std::map<std::string, StateCost> costs;
  size_t attempts = 0, received = 0;
  MergeStats merged;
  for (;; ++attempts) {
    if (attempts >= 20) return report(ctx, Error(Code::not_fast_forward, "the central server kept moving: gave up after 20 tries"));
    XMAP_ASSIGN_OR_REPORT(Repository r, open_repository(ctx));
    Clock downloading;
    FetchOptions fo;
    if (Status s = add_signature_check(ctx, r, fo); !s.ok()) return report(ctx, s);
    auto f = fetch_verified(r.git_dir(), r.format(), url, "", fo);
    downloading.add_to(costs["downloading"]);
    if (!f.ok() && f.status().code() != Code::not_found) return report(ctx, f.status());
    if (f.ok()) {
      costs["downloading"].bytes_received += f->bytes;
      costs["downloading"].pack_bytes += f->pack_bytes;
      received += f->objects;
      Oid theirs;
      for (const auto& [b, id] : f->branches)
        if (b == f->head_branch) theirs = id;
      Clock merging;
      XMAP_ASSIGN_OR_REPORT(MergeResult m, merge_fetched(ctx, theirs, configured ? a.peers.front() + "/" + f->head_branch : url, commit));
      merged.matched += m.stats.matched;
      merged.inserted += m.stats.inserted;
      merging.add_to(costs["merging"]);
    }
    Clock pushing;
    Status p = push_branch(repo.git_dir(), url, "main", FetchOptions{});
    pushing.add_to(costs["pushing"]);
    if (p.ok()) break;
    if (p.code() != Code::not_fast_forward) return report(ctx, p);
  }
  XMAP_ASSIGN_OR_REPORT(Repository after, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(Oid head, after.head());
  if (a.json) {
    nlohmann::json states = nlohmann::json::object();
    for (const auto& [name, c] : costs) states[name] = cost_json(c);
    *ctx.out << nlohmann::json{{"agent", commit.agent}, {"strategy", "central"}, {"server", url},
                               {"retries", attempts}, {"objects", received}, {"inserted", merged.inserted},
                               {"matched", merged.matched}, {"head", head.hex()}, {"states", states}}
                    .dump()
             << "\n";
  } else {
    *ctx.out << fmt::format("central {}: {} inserted, {} matched, pushed {} after {} retries\n", url, merged.inserted,
                            merged.matched, head.short_hex(), attempts);
  }
  return kExitOk;
}

}  // namespace

void setup_trade(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<TradeArgs>();
  CLI::App* cmd = app.add_subcommand("trade", "Trade map data with peers: tender, choose, buy, merge");
  cmd->add_option("PEER", a->peers, "Market endpoints HOST:PORT (central: the server's git URL or remote)")->required();
  cmd->add_option("--strategy", a->strategy,
                  "all, bandit-explore, bandit-exploit, bandit-explore-exploit (default) or central");
  cmd->add_option("--shopping", a->shopping, "Buy products: current, window or recommend (default: the whole map)");
  cmd->add_option("--window", a->window, "Hops of adjacent products a window shopper buys (default 1)");
  cmd->add_option("--product", a->product, "The current product (default: that of the newest own node)");
  cmd->add_option("--budget", a->budget, "Bytes on the wire a tender's sample may take (default 65536)");
  cmd->add_option("--max-features", a->max_features, "Features kept per sampled node (default: all)");
  cmd->add_option("--epsilon", a->epsilon, "Probability of exploring, bandit-explore-exploit (default 0.1)");
  cmd->add_option("--exploit", a->exploit, "How exploiting chooses: tender (default) or best-mean");
  cmd->add_option("--seed", a->seed, "Seed of the exploration draws (default 0)");
  cmd->add_option("--timeout", a->timeout_ms, "Milliseconds to wait for a peer (default 5000)");
  cmd->add_option("--agent", a->agent, "Agent name of the merge commits");
  cmd->add_flag("--json", a->json, "Print JSON");
  cmd->callback([a, &ctx] { ctx.exit_code = run_trade(ctx, *a); });
}

}  // namespace xmap::cli
