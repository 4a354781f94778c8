#include "xmap/market/beliefs.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>

#include <nlohmann/json.hpp>

namespace xmap {

void Belief::observe(double m) {
  ++count;
  const double delta = m - mean;
  mean += delta / static_cast<double>(count);
  m2 += delta * (m - mean);
}

double Belief::variance() const { return count < 2 ? 0.0 : m2 / static_cast<double>(count - 1); }

void Ledger::record_purchase(const Measurement& m) {
  Measurement copy = m;
  copy.value = std::isfinite(copy.value) ? std::clamp(copy.value, -kMaxValue, kMaxValue) : 0.0;
  beliefs[copy.seller].observe(copy.value);
  if (!copy.product.empty()) product_beliefs[{copy.product, copy.seller}].observe(copy.value);
  auto& bought = purchased[copy.product.empty() ? std::string("*") : copy.product];
  bought.insert(copy.nodes.begin(), copy.nodes.end());
  ++trades;
  record.push_back(std::move(copy));
  if (record.size() > max_record)
    record.erase(record.begin(), record.begin() + static_cast<std::ptrdiff_t>(record.size() - max_record));
}

void Ledger::record_sale(const std::string& buyer, const std::string& product, std::span<const Uuid> nodes) {
  ++sales_to[buyer];
  const std::string key = product.empty() ? std::string("*") : product;
  for (const Uuid& id : nodes) {
    bool foreign = std::any_of(purchased.begin(), purchased.end(),
                               [&](const auto& p) { return p.second.count(id) > 0; });
    if (!foreign) sold[key].insert(id);
  }
}

// ---- serialisation ----

namespace {

void put_string(std::string& out, std::string_view s) {
  out.push_back('"');
  for (char ch : s) {
    unsigned char c = static_cast<unsigned char>(ch);
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      case '\b': out += "\\b"; break;
      case '\f': out += "\\f"; break;
      default:
        if (c < 0x20) out += fmt::format("\\u{:04x}", c);
        else out.push_back(ch);
    }
  }
  out.push_back('"');
}

void put_real(std::string& out, double v) {
  if (v == 0) v = 0;  // -0 would read back as the integer 0 and re-serialise differently
  out += fmt::format("{:.17g}", v);
}

void put_belief(std::string& out, const Belief& b) {
  out += fmt::format("{{\"count\":{},\"m2\":", b.count);
  put_real(out, b.m2);
  out += ",\"mean\":";
  put_real(out, b.mean);
  out.push_back('}');
}

void put_ids(std::string& out, const auto& ids) {
  out.push_back('[');
  bool first = true;
  for (const Uuid& id : ids) {
    if (!first) out.push_back(',');
    first = false;
    put_string(out, id.to_string());
  }
  out.push_back(']');
}

void put_id_sets(std::string& out, const std::map<std::string, std::set<Uuid>>& m) {
  out.push_back('{');
  bool first = true;
  for (const auto& [k, ids] : m) {
    if (!first) out.push_back(',');
    first = false;
    put_string(out, k);
    out.push_back(':');
    put_ids(out, ids);
  }
  out.push_back('}');
}

}  // namespace

std::string Ledger::serialize() const {
  std::string out = "{\"beliefs\":{";
  bool first = true;
  for (const auto& [seller, b] : beliefs) {
    if (!first) out.push_back(',');
    first = false;
    put_string(out, seller);
    out.push_back(':');
    put_belief(out, b);
  }
  out += fmt::format("}},\"max_record\":{},\"product_beliefs\":{{", max_record);
  // Nested by product, then seller: the map's (product, seller) order is the byte order of
  // the nested keys.
  for (auto it = product_beliefs.begin(); it != product_beliefs.end();) {
    if (it != product_beliefs.begin()) out.push_back(',');
    const std::string& product = it->first.first;
    put_string(out, product);
    out += ":{";
    for (bool inner_first = true; it != product_beliefs.end() && it->first.first == product; ++it) {
      if (!inner_first) out.push_back(',');
      inner_first = false;
      put_string(out, it->first.second);
      out.push_back(':');
      put_belief(out, it->second);
    }
    out.push_back('}');
  }
  out += "},\"purchased\":";
  put_id_sets(out, purchased);
  out += ",\"record\":[";
  for (size_t i = 0; i < record.size(); ++i) {
    const Measurement& m = record[i];
    if (i) out.push_back(',');
    out += "{\"nodes\":";
    put_ids(out, m.nodes);
    out += ",\"product\":";
    put_string(out, m.product);
    out += ",\"seller\":";
    put_string(out, m.seller);
    out += fmt::format(",\"trade\":{},\"value\":", m.trade);
    put_real(out, m.value);
    out.push_back('}');
  }
  out += "],\"sales_to\":{";
  first = true;
  for (const auto& [buyer, n] : sales_to) {
    if (!first) out.push_back(',');
    first = false;
    put_string(out, buyer);
    out += fmt::format(":{}", n);
  }
  out += "},\"sold\":";
  put_id_sets(out, sold);
  out += fmt::format(",\"trades\":{},\"version\":1}}\n", trades);
  return out;
}

// ---- parsing ----

namespace {

using json = nlohmann::json;

Status bad(std::string_view path, std::string_view what) {
  return Error(Code::invalid, "ledger: {} {}", path, what);
}

Status check_object(const json& j, std::string_view path, std::initializer_list<const char*> keys) {
  if (!j.is_object()) return bad(path, "is not an object");
  for (const char* k : keys)
    if (!j.contains(k)) return bad(fmt::format("{}.{}", path, k), "is missing");
  for (const auto& item : j.items()) {
    const std::string& k = item.key();  // (clang 14 cannot capture a structured binding)
    if (std::none_of(keys.begin(), keys.end(), [&](const char* want) { return k == want; }))
      return bad(fmt::format("{}.{}", path, k), "is not a known field");
  }
  return Status::Ok();
}

Result<uint64_t> get_count(const json& j, const std::string& path) {
  if (j.is_number_unsigned()) return j.get<uint64_t>();
  if (j.is_number_integer()) return bad(path, "is negative");
  if (j.is_number()) return bad(path, "is not an integer");
  return bad(path, "is not a number");
}

Result<double> get_real(const json& j, const std::string& path) {
  if (!j.is_number()) return bad(path, "is not a number");
  double v = j.get<double>();
  if (!std::isfinite(v)) return bad(path, "is not finite");
  return v;
}

Result<double> get_price(const json& j, const std::string& path) {
  XMAP_ASSIGN(double v, get_real(j, path));
  if (std::abs(v) > Ledger::kMaxValue) return bad(path, fmt::format("is beyond ±{}", Ledger::kMaxValue));
  return v;
}

Result<std::string> get_string(const json& j, const std::string& path) {
  if (!j.is_string()) return bad(path, "is not a string");
  return j.get<std::string>();
}

Result<Belief> get_belief(const json& j, const std::string& path) {
  XMAP_TRY(check_object(j, path, {"count", "m2", "mean"}));
  Belief b;
  XMAP_ASSIGN(b.count, get_count(j["count"], path + ".count"));
  XMAP_ASSIGN(b.m2, get_real(j["m2"], path + ".m2"));
  XMAP_ASSIGN(b.mean, get_price(j["mean"], path + ".mean"));
  if (b.m2 < 0) return bad(path + ".m2", "is negative");
  if (b.count == 0 && b.mean != 0) return bad(path + ".mean", "is not 0 with no observations");
  if (b.count < 2 && b.m2 != 0) return bad(path + ".m2", "is not 0 with fewer than 2 observations");
  return b;
}

Result<Uuid> get_uuid(const json& j, const std::string& path) {
  XMAP_ASSIGN(std::string s, get_string(j, path));
  auto id = Uuid::parse(s);
  if (!id) return bad(path, fmt::format("is not a UUID ('{}')", s));
  return *id;
}

Result<std::vector<Uuid>> get_ids(const json& j, const std::string& path) {
  if (!j.is_array()) return bad(path, "is not an array");
  std::vector<Uuid> ids;
  ids.reserve(j.size());
  for (size_t i = 0; i < j.size(); ++i) {
    XMAP_ASSIGN(Uuid id, get_uuid(j[i], fmt::format("{}[{}]", path, i)));
    ids.push_back(id);
  }
  return ids;
}

Status get_id_sets(const json& j, const std::string& path, std::map<std::string, std::set<Uuid>>& out) {
  if (!j.is_object()) return bad(path, "is not an object");
  for (const auto& [k, v] : j.items()) {
    const std::string p = fmt::format("{}.{}", path, k);
    XMAP_ASSIGN(std::vector<Uuid> ids, get_ids(v, p));
    std::set<Uuid>& set = out[k];
    for (const Uuid& id : ids)
      if (!set.insert(id).second) return bad(p, fmt::format("lists {} twice", id.to_string()));
  }
  return Status::Ok();
}

}  // namespace

Result<Ledger> Ledger::parse(std::string_view text) {
  // nlohmann keeps the last of two equal keys; a ledger with two is not one we wrote.
  std::vector<std::set<std::string>> open;
  std::string duplicate;
  auto watch = [&](int, json::parse_event_t event, json& parsed) {
    if (event == json::parse_event_t::object_start) open.emplace_back();
    else if (event == json::parse_event_t::object_end && !open.empty()) open.pop_back();
    else if (event == json::parse_event_t::key && !open.empty() && parsed.is_string() &&
             !open.back().insert(parsed.get<std::string>()).second && duplicate.empty())
      duplicate = parsed.get<std::string>();
    return true;
  };
  json j;
  try {
    j = json::parse(text.begin(), text.end(), watch);
  } catch (const json::exception& e) {
    return Error(Code::invalid, "ledger: not JSON: {}", e.what());
  }
  if (!duplicate.empty()) return bad(fmt::format("key '{}'", duplicate), "appears twice in one object");
  if (!j.is_object()) return bad("document", "is not an object");
  if (!j.contains("version")) return bad("version", "is missing");
  if (!j["version"].is_number_unsigned() || j["version"].get<uint64_t>() != 1)
    return bad("version", fmt::format("is {}, not 1", j["version"].dump()));
  XMAP_TRY(check_object(j, "ledger", {"beliefs", "max_record", "product_beliefs", "purchased", "record",
                                      "sales_to", "sold", "trades", "version"}));
  Ledger l;
  const json& jb = j["beliefs"];
  if (!jb.is_object()) return bad("beliefs", "is not an object");
  for (const auto& [seller, v] : jb.items()) {
    XMAP_ASSIGN(l.beliefs[seller], get_belief(v, "beliefs." + seller));
  }
  XMAP_ASSIGN(uint64_t max_record, get_count(j["max_record"], "max_record"));
  l.max_record = static_cast<size_t>(max_record);
  const json& jp = j["product_beliefs"];
  if (!jp.is_object()) return bad("product_beliefs", "is not an object");
  for (const auto& [product, sellers] : jp.items()) {
    const std::string p = "product_beliefs." + product;
    if (product.empty()) return bad(p, "has an empty product name");
    if (!sellers.is_object()) return bad(p, "is not an object");
    for (const auto& [seller, v] : sellers.items()) {
      XMAP_ASSIGN(Belief b, get_belief(v, p + "." + seller));
      l.product_beliefs[std::pair(product, seller)] = b;
    }
  }
  XMAP_TRY(get_id_sets(j["purchased"], "purchased", l.purchased));
  const json& jr = j["record"];
  if (!jr.is_array()) return bad("record", "is not an array");
  if (jr.size() > l.max_record)
    return bad("record", fmt::format("has {} entries, more than max_record {}", jr.size(), l.max_record));
  for (size_t i = 0; i < jr.size(); ++i) {
    const std::string p = fmt::format("record[{}]", i);
    const json& e = jr[i];
    XMAP_TRY(check_object(e, p, {"nodes", "product", "seller", "trade", "value"}));
    Measurement m;
    XMAP_ASSIGN(m.nodes, get_ids(e["nodes"], p + ".nodes"));
    XMAP_ASSIGN(m.product, get_string(e["product"], p + ".product"));
    XMAP_ASSIGN(m.seller, get_string(e["seller"], p + ".seller"));
    XMAP_ASSIGN(m.trade, get_count(e["trade"], p + ".trade"));
    XMAP_ASSIGN(m.value, get_price(e["value"], p + ".value"));
    l.record.push_back(std::move(m));
  }
  const json& js = j["sales_to"];
  if (!js.is_object()) return bad("sales_to", "is not an object");
  for (const auto& [buyer, v] : js.items()) {
    XMAP_ASSIGN(l.sales_to[buyer], get_count(v, "sales_to." + buyer));
  }
  XMAP_TRY(get_id_sets(j["sold"], "sold", l.sold));
  XMAP_ASSIGN(l.trades, get_count(j["trades"], "trades"));
  return l;
}

}  // namespace xmap
