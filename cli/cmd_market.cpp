// xmap market: each step of a trade by hand, so that a shell script can run a trade loop
// against real peers: sample, tender, catalogue, advise, buy, beliefs, publish.
#include <fstream>
#include <iterator>

#include "market.h"
#include "vision.h"

namespace xmap::cli {
namespace {

struct MarketArgs {
  std::string peer;
  std::string for_peer;  // sample: budget the tender request to this peer, headers included
  std::vector<std::string> peers;
  std::string product;
  std::string sample_file;
  std::string output;
  size_t budget = 64 << 10;
  uint32_t max_features = 0;
  int timeout_ms = 5000;
  std::string agent;
  bool json = false;
};

int print_json(Context& ctx, const nlohmann::json& j) {
  *ctx.out << j.dump() << "\n";
  return kExitOk;
}

// sample: the robot's own live nodes, ranked by γ, within a byte budget: the sample alone, or
// with --for PEER the whole tender request to that peer (its request line and headers too).
int run_sample(Context& ctx, const MarketArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  std::string agent = resolve_agent(repo, a.agent);
  XMAP_ASSIGN_OR_REPORT(Oid head, repo.head());
  XMAP_ASSIGN_OR_REPORT(CommitInfo info, repo.read_commit(head));
  std::vector<Node> own;
  std::vector<double> values;
  Status s = repo.for_each(info.tree, EntryKind::node, [&](const Uuid&, const Oid& blob) -> Status {
    XMAP_ASSIGN(Node n, repo.read_node(blob));
    if (n.agent != agent) return Status::Ok();
    XMAP_ASSIGN(double v, value_in_state(repo, info.tree, n));
    own.push_back(std::move(n));
    values.push_back(v);
    return Status::Ok();
  });
  if (!s.ok()) return report(ctx, s);
  SampleOptions o;
  o.budget_bytes = a.budget;
  o.max_features = a.max_features;
  if (!a.for_peer.empty()) {
    XMAP_ASSIGN_OR_REPORT(PeerAddress to, parse_peer(a.for_peer));
    o.overhead_bytes = net::Client::request_overhead(to.host, to.port, kPathTender, kSampleType, a.budget);
  }
  XMAP_ASSIGN_OR_REPORT(Sample sample, make_sample(own, values, o));
  std::string bytes = encode_sample(sample);
  if (a.output.empty() || a.output == "-") {
    ctx.out->write(bytes.data(), std::streamsize(bytes.size()));
  } else {
    std::ofstream f(a.output, std::ios::binary | std::ios::trunc);
    f.write(bytes.data(), std::streamsize(bytes.size()));
    if (!f) return report(ctx, Error(Code::io, "unable to write '{}'", a.output));
  }
  // The report goes to standard output unless the sample itself does.
  std::ostream& report_to = a.output.empty() || a.output == "-" ? *ctx.err : *ctx.out;
  if (a.json)
    report_to << nlohmann::json{{"nodes", sample.nodes.size()}, {"of", own.size()}, {"bytes", bytes.size()},
                               {"budget", a.budget}, {"overhead", o.overhead_bytes}}
                    .dump()
             << "\n";
  return kExitOk;
}

int run_tender(Context& ctx, const MarketArgs& a) {
  XMAP_ASSIGN_OR_REPORT(std::string bytes, read_file(a.sample_file, kMaxSampleBytes));
  XMAP_ASSIGN_OR_REPORT(Sample sample, decode_sample(bytes, kMaxSampleNodes));
  (void)sample;  // checked here so that a bad file is refused before anything is sent
  nlohmann::json offers = nlohmann::json::array();
  int code = kExitOk;
  for (const std::string& p : a.peers) {
    XMAP_ASSIGN_OR_REPORT(PeerAddress addr, parse_peer(p));
    net::Client client(addr.host, addr.port, client_limits(a.timeout_ms));
    auto t = post_tender(client, bytes);
    if (!t.ok()) {
      *ctx.err << fmt::format("warning: {}: {}\n", p, t.status().message());
      offers.push_back({{"peer", p}, {"error", t.status().message()}});
      code = kExitRefused;
      continue;
    }
    if (!a.json)
      *ctx.out << fmt::format("{} {} {:.6g} {}/{}\n", p, t->agent, t->offer, t->localised, t->nodes);
    offers.push_back({{"peer", p}, {"seller", t->agent}, {"offer", t->offer}, {"localised", t->localised},
                      {"nodes", t->nodes}, {"seconds", t->seconds}, {"bytes_sent", client.bytes_sent()}});
  }
  if (a.json) print_json(ctx, {{"offers", offers}});
  return code;
}

int run_catalogue(Context& ctx, const MarketArgs& a) {
  Catalogue c;
  if (a.peer.empty()) {
    XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
    XMAP_ASSIGN_OR_REPORT(auto policy, repo_product_policy(repo));
    XMAP_ASSIGN_OR_REPORT(c, own_catalogue(repo, *policy, resolve_agent(repo, a.agent)));
  } else {
    XMAP_ASSIGN_OR_REPORT(PeerAddress addr, parse_peer(a.peer));
    net::Client client(addr.host, addr.port, client_limits(a.timeout_ms));
    XMAP_ASSIGN_OR_REPORT(c, get_catalogue(client));
  }
  if (a.json) return print_json(ctx, catalogue_json(c));
  for (const CatalogueItem& i : c.items)
    *ctx.out << fmt::format("{} {} {}\n", i.product.empty() ? "-" : i.product, i.nodes, i.commit.short_hex());
  return kExitOk;
}

// publish: freezes what `xmap serve --published` serves (the map's commit and the ledger's).
int run_publish(Context& ctx, const MarketArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(auto policy, repo_product_policy(repo));
  XMAP_ASSIGN_OR_REPORT(Published p, publish_for_serving(repo, *policy, resolve_agent(repo, a.agent)));
  if (a.json)
    return print_json(ctx, {{"head", p.head.hex()}, {"ledger", p.ledger ? nlohmann::json(p.ledger->hex()) : nlohmann::json()}});
  *ctx.out << fmt::format("published {}{}\n", p.head.short_hex(),
                          p.ledger ? fmt::format(" (ledger {})", p.ledger->short_hex()) : std::string());
  return kExitOk;
}

int run_advise(Context& ctx, const MarketArgs& a) {
  std::string agent;
  std::vector<Advisory> advisories;
  std::vector<Advertisement> ads;
  if (a.peer.empty()) {
    XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
    agent = resolve_agent(repo, a.agent);
    XMAP_ASSIGN_OR_REPORT(StoredLedger l, load_ledger(repo));
    advisories = xmap::advisories(l.ledger);
    ads = xmap::advertisements(l.ledger, 5);
  } else {
    XMAP_ASSIGN_OR_REPORT(PeerAddress addr, parse_peer(a.peer));
    net::Client client(addr.host, addr.port, client_limits(a.timeout_ms));
    XMAP_ASSIGN_OR_REPORT(Hello hello, get_hello(client));
    XMAP_ASSIGN_OR_REPORT(advisories, get_advisories(client));
    XMAP_ASSIGN_OR_REPORT(ads, get_advertisements(client));
    agent = hello.agent;
  }
  if (a.json) {
    nlohmann::json j = advisories_json(agent, advisories);
    j["advertisements"] = advertisements_json(agent, ads)["advertisements"];
    return print_json(ctx, j);
  }
  for (const Advisory& x : advisories)
    *ctx.out << fmt::format("advisory {} {} {:.6g} {}\n", x.product, x.seller, x.mean, x.count);
  for (const Advertisement& x : ads) *ctx.out << fmt::format("advertisement {} {}\n", x.product, x.sold);
  return kExitOk;
}

// buy: one product (or with no PRODUCT the whole map) from one seller, recorded in the ledger
// as a trade with it, and a receipt sent.
int run_buy(Context& ctx, const MarketArgs& a) {
  XMAP_ASSIGN_OR_REPORT(PeerAddress addr, parse_peer(a.peer));
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository_for_write(ctx));
  XMAP_ASSIGN_OR_REPORT(PatchOptions commit, patch_options(ctx, repo, a.agent, ""));
  net::Client client(addr.host, addr.port, client_limits(a.timeout_ms));
  XMAP_ASSIGN_OR_REPORT(Hello hello, get_hello(client));
  if (Status s = check_peer_format(repo, hello); !s.ok()) return report(ctx, s);
  std::optional<CatalogueItem> item;
  if (!a.product.empty()) {
    XMAP_ASSIGN_OR_REPORT(Catalogue c, get_catalogue(client));
    for (const CatalogueItem& i : c.items)
      if (i.product == a.product) item = i;
    if (!item) return report(ctx, Error(Code::invalid, "{} does not sell '{}'", hello.agent, a.product));
  }
  XMAP_ASSIGN_OR_REPORT(Purchase p, buy(ctx, hello, item, commit));
  XMAP_ASSIGN_OR_REPORT(Repository after, open_repository(ctx));
  Signature who{commit.agent, commit.agent + "@xmap", commit.time, commit.offset_minutes};
  Belief before, now;
  XMAP_ASSIGN_OR_REPORT(Ledger l, update_ledger(after, who, fmt::format("bought from {}", p.seller), [&](Ledger& ledger) {
                          if (auto it = ledger.beliefs.find(p.seller); it != ledger.beliefs.end()) before = it->second;
                          ledger.record_purchase(measurement_of(p, ledger.trades));
                          return Status::Ok();
                        }));
  now = l.beliefs[p.seller];
  if (Status s = post_receipt(client, Receipt{commit.agent, p.product, p.commit, p.nodes}); !s.ok())
    *ctx.err << fmt::format("warning: {}: receipt refused: {}\n", p.seller, s.message());
  if (a.json)
    return print_json(ctx, {{"seller", p.seller}, {"product", p.product}, {"commit", p.commit.hex()},
                            {"nodes", p.nodes.size()}, {"value", p.price.value}, {"bytes", p.bytes},
                            {"objects", p.objects}, {"matched", p.merge.matched},
                            {"belief", {{"before", belief_json(before)}, {"after", belief_json(now)}}}});
  *ctx.out << fmt::format("bought {} from {}: {} nodes at {:.6g}, {} bytes\n", p.product.empty() ? "the map" : p.product,
                          p.seller, p.nodes.size(), p.price.value, p.bytes);
  return kExitOk;
}

int run_beliefs(Context& ctx, const MarketArgs& a) {
  XMAP_ASSIGN_OR_REPORT(Repository repo, open_repository(ctx));
  XMAP_ASSIGN_OR_REPORT(StoredLedger l, load_ledger(repo));
  if (a.json) {
    nlohmann::json sellers = nlohmann::json::object(), products = nlohmann::json::array();
    for (const auto& [seller, b] : l.ledger.beliefs) sellers[seller] = belief_json(b);
    for (const auto& [key, b] : l.ledger.product_beliefs) {
      nlohmann::json x = belief_json(b);
      x["product"] = key.first;
      x["seller"] = key.second;
      products.push_back(x);
    }
    nlohmann::json purchased = nlohmann::json::object(), sold = nlohmann::json::object();
    for (const auto& [p, ids] : l.ledger.purchased) purchased[p] = ids.size();
    for (const auto& [p, ids] : l.ledger.sold) sold[p] = ids.size();
    return print_json(ctx, {{"trades", l.ledger.trades}, {"sellers", sellers}, {"products", products},
                            {"purchased", purchased}, {"sold", sold}, {"sales_to", l.ledger.sales_to},
                            {"record", l.ledger.record.size()}});
  }
  *ctx.out << fmt::format("trades {}\n", l.ledger.trades);
  for (const auto& [seller, b] : l.ledger.beliefs)
    *ctx.out << fmt::format("seller {} mean {:.6g} variance {:.6g} count {}\n", seller, b.mean, b.variance(), b.count);
  for (const auto& [key, b] : l.ledger.product_beliefs)
    *ctx.out << fmt::format("product {} seller {} mean {:.6g} count {}\n", key.first, key.second, b.mean, b.count);
  return kExitOk;
}

}  // namespace

void setup_market(CLI::App& app, Context& ctx) {
  CLI::App* cmd = app.add_subcommand("market", "Each step of a trade by hand: sample, tender, catalogue, ...");
  cmd->require_subcommand(1);
  auto common = [&](CLI::App* sub, const std::shared_ptr<MarketArgs>& a) {
    sub->add_option("--timeout", a->timeout_ms, "Milliseconds to wait for a peer (default 5000)");
    sub->add_option("--agent", a->agent, "This robot's name (default: xmap.agent)");
    sub->add_flag("--json", a->json, "Print JSON");
  };
  {
    auto a = std::make_shared<MarketArgs>();
    CLI::App* sub = cmd->add_subcommand("sample", "Write a sample of this robot's own nodes, ranked by value");
    sub->add_option("--budget", a->budget, "Most bytes the sample may take (default 65536)");
    sub->add_option("--max-features", a->max_features, "Features kept per node (default: all)");
    sub->add_option("-o,--output", a->output, "Write the sample here (default: standard output)");
    sub->add_option("--for", a->for_peer, "Budget the whole tender request to this peer, headers included");
    common(sub, a);
    sub->callback([a, &ctx] { ctx.exit_code = run_sample(ctx, *a); });
  }
  {
    auto a = std::make_shared<MarketArgs>();
    CLI::App* sub = cmd->add_subcommand("tender", "Send a sample to sellers and print their offers");
    sub->add_option("PEER", a->peers, "Market endpoints HOST:PORT")->required();
    sub->add_option("--sample", a->sample_file, "The sample (from xmap market sample)")->required();
    common(sub, a);
    sub->callback([a, &ctx] { ctx.exit_code = run_tender(ctx, *a); });
  }
  {
    auto a = std::make_shared<MarketArgs>();
    CLI::App* sub = cmd->add_subcommand("catalogue", "The products this robot (or a peer) sells");
    sub->add_option("PEER", a->peer, "A peer's market endpoint (default: this robot, publishing first)");
    common(sub, a);
    sub->callback([a, &ctx] { ctx.exit_code = run_catalogue(ctx, *a); });
  }
  {
    auto a = std::make_shared<MarketArgs>();
    CLI::App* sub = cmd->add_subcommand("advise", "Advisories (favourite sellers) and advertisements (best sellers)");
    sub->add_option("PEER", a->peer, "A peer's market endpoint (default: this robot's ledger)");
    common(sub, a);
    sub->callback([a, &ctx] { ctx.exit_code = run_advise(ctx, *a); });
  }
  {
    auto a = std::make_shared<MarketArgs>();
    CLI::App* sub = cmd->add_subcommand("buy", "Buy a product (or the whole map) from a seller and merge it");
    sub->add_option("PEER", a->peer, "The seller's market endpoint")->required();
    sub->add_option("PRODUCT", a->product, "The product (default: the whole map)");
    common(sub, a);
    sub->callback([a, &ctx] { ctx.exit_code = run_buy(ctx, *a); });
  }
  {
    auto a = std::make_shared<MarketArgs>();
    CLI::App* sub = cmd->add_subcommand("publish", "Book sales, freeze the map and ledger xmap serve --published serves");
    sub->add_option("--agent", a->agent, "This robot's name (default: xmap.agent)");
    sub->add_flag("--json", a->json, "Print JSON");
    sub->callback([a, &ctx] { ctx.exit_code = run_publish(ctx, *a); });
  }
  {
    auto a = std::make_shared<MarketArgs>();
    CLI::App* sub = cmd->add_subcommand("beliefs", "This robot's beliefs about its sellers, purchases and sales");
    common(sub, a);
    sub->callback([a, &ctx] { ctx.exit_code = run_beliefs(ctx, *a); });
  }
}

}  // namespace xmap::cli
