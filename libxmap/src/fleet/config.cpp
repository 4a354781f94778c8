#include "xmap/fleet/config.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <arpa/inet.h>

#include <yaml-cpp/yaml.h>

#include "xmap/model/codec.h"

namespace xmap::fleet {

const char* assignment_name(Assignment a) {
  switch (a) {
    case Assignment::permute: return "permute";
    case Assignment::fixed: return "fixed";
    case Assignment::random: return "random";
  }
  return "?";
}

const std::vector<std::string>& known_arms() {
  static const std::vector<std::string> arms = {"ebn",           "all", "bandit-explore", "bandit-exploit",
                                                "bandit-explore-exploit", "central"};
  return arms;
}

namespace {

// A failure while reading one key: the message, and the node it is about (for its line).
struct Bad {
  std::string message;
  YAML::Mark mark;
};

std::string where(const YAML::Mark& m) { return m.line >= 0 ? fmt::format("line {}", m.line + 1) : "?"; }

template <typename T>
T scalar(const YAML::Node& n, const std::string& key) {
  if (!n.IsScalar()) throw Bad{fmt::format("'{}' wants a single value", key), n.Mark()};
  try {
    return n.as<T>();
  } catch (const YAML::Exception&) {
    throw Bad{fmt::format("'{}': '{}' is not {}", key, n.Scalar(),
                          std::is_same_v<T, bool> ? "true or false"
                          : std::is_floating_point_v<T> ? "a number"
                          : std::is_integral_v<T> ? "a non-negative integer"
                                                  : "text"),
              n.Mark()};
  }
}

template <typename T>
T integer(const YAML::Node& n, const std::string& key, T lo, T hi) {
  // yaml-cpp reads "-1" into an unsigned by wrapping; read signed and check.
  long long v = scalar<long long>(n, key);
  if (v < static_cast<long long>(lo) || v > static_cast<long long>(hi))
    throw Bad{fmt::format("'{}' must be in [{}, {}], not {}", key, lo, hi, v), n.Mark()};
  return static_cast<T>(v);
}

double number(const YAML::Node& n, const std::string& key, double lo, double hi) {
  double v = scalar<double>(n, key);
  if (!std::isfinite(v) || v < lo || v > hi)
    throw Bad{fmt::format("'{}' must be in [{}, {}], not {}", key, lo, hi, n.Scalar()), n.Mark()};
  return v;
}

std::vector<std::string> names(const YAML::Node& n, const std::string& key) {
  if (!n.IsSequence()) throw Bad{fmt::format("'{}' wants a list", key), n.Mark()};
  std::vector<std::string> out;
  for (const YAML::Node& e : n) {
    std::string s = scalar<std::string>(e, key);
    if (s.empty() || s.size() > 64 || s.find_first_of(" \t/\\") != std::string::npos)
      throw Bad{fmt::format("'{}': '{}' is not a name (1-64 characters, no spaces or slashes)", key, s), e.Mark()};
    out.push_back(std::move(s));
  }
  if (out.empty()) throw Bad{fmt::format("'{}' is empty", key), n.Mark()};
  return out;
}

void check_keys(const YAML::Node& map, const std::set<std::string>& allowed, const std::string& what) {
  std::set<std::string> seen;
  for (const auto& kv : map) {
    std::string k = kv.first.as<std::string>();
    // yaml-cpp keeps the first of a key written twice; the second would pass unread.
    if (!seen.insert(k).second) throw Bad{fmt::format("'{}' is given twice in {}", k, what), kv.first.Mark()};
    if (!allowed.count(k)) {
      std::string list;
      for (const std::string& a : allowed) list += (list.empty() ? "" : ", ") + a;
      throw Bad{fmt::format("unknown key '{}' in {} (known: {})", k, what, list), kv.first.Mark()};
    }
  }
}

std::string ipv4(const YAML::Node& n, const std::string& key) {
  std::string s = scalar<std::string>(n, key);
  in_addr a{};
  if (::inet_pton(AF_INET, s.c_str(), &a) != 1)
    throw Bad{fmt::format("'{}': '{}' is not an IPv4 address (a.b.c.d)", key, s), n.Mark()};
  return s;
}

// `hosts:`: board, launch, program and robots (every robot of the fleet, each an address).
HostsConfig read_hosts(const YAML::Node& h, const std::vector<std::string>& robots) {
  if (!h.IsMap()) throw Bad{"'hosts' wants board, launch and robots", h.Mark()};
  check_keys(h, {"board", "launch", "program", "robots"}, "'hosts'");
  HostsConfig c;
  if (!h["board"]) throw Bad{"'hosts' has no 'board': the address robots reach the coordinator at", h.Mark()};
  c.board = ipv4(h["board"], "hosts.board");
  if (!h["launch"]) throw Bad{"'hosts' has no 'launch': the command that starts a robot on its host", h.Mark()};
  const YAML::Node l = h["launch"];
  if (!l.IsSequence() || l.size() == 0)
    throw Bad{"'hosts.launch' wants a list of words, e.g. [ssh, -n, \"{address}\"]", l.Mark()};
  for (const YAML::Node& w : l) {
    std::string word = scalar<std::string>(w, "hosts.launch");
    // Only the two placeholders: a typo such as {adress} must not reach a shell on a host.
    for (size_t at = word.find('{'); at != std::string::npos; at = word.find('{', at + 1)) {
      size_t end = word.find('}', at);
      std::string p = word.substr(at, end == std::string::npos ? std::string::npos : end - at + 1);
      if (p != "{robot}" && p != "{address}")
        throw Bad{fmt::format("'hosts.launch': '{}' is not {{robot}} or {{address}}", p), w.Mark()};
    }
    c.launch.push_back(std::move(word));
  }
  if (c.launch.front().empty()) throw Bad{"'hosts.launch' starts with an empty word", l.Mark()};
  if (auto p = h["program"]) {
    c.program = scalar<std::string>(p, "hosts.program");
    if (c.program.empty() || c.program.front() != '/')
      throw Bad{fmt::format("'hosts.program': '{}' is not an absolute path", c.program), p.Mark()};
  }
  const YAML::Node r = h["robots"];
  if (!r || !r.IsMap()) throw Bad{"'hosts.robots' wants each robot's address (robot1: 10.0.0.11)", r ? r.Mark() : h.Mark()};
  check_keys(r, std::set<std::string>(robots.begin(), robots.end()), "'hosts.robots'");
  // Two robots may share a host (their servers take ports of their own), and the coordinator
  // may be on one of them.
  for (const std::string& robot : robots) {
    if (!r[robot]) throw Bad{fmt::format("'hosts.robots' gives no address for '{}'", robot), r.Mark()};
    c.address[robot] = ipv4(r[robot], "hosts.robots." + robot);
  }
  return c;
}

Config read(const YAML::Node& root) {
  if (!root.IsMap()) throw Bad{"the file is not a mapping of keys to values", root.Mark()};
  check_keys(root,
             {"name", "world", "streets", "robots", "rounds", "logs", "assignment", "arms", "choice", "shopping",
              "window", "budget", "max_features", "epsilon", "exploit", "latency_ms", "netns", "hosts", "trials",
              "seed", "change"},
             "the fleet");
  Config c;
  if (auto n = root["name"]) {
    c.name = scalar<std::string>(n, "name");
    if (c.name.empty() || c.name.size() > 64 || !valid_agent_name(c.name))
      throw Bad{fmt::format("'name': '{}' is not a name ([A-Za-z0-9._-], 1-64)", c.name), n.Mark()};
  }
  if (auto w = root["world"]) {
    if (!w.IsMap()) throw Bad{"'world' wants 'seed' or 'dir'", w.Mark()};
    check_keys(w, {"seed", "dir"}, "'world'");
    if (w["seed"]) c.world_seed = integer<uint64_t>(w["seed"], "world.seed", 0, uint64_t(1) << 53);
    if (w["dir"]) c.world_dir = scalar<std::string>(w["dir"], "world.dir");
  }
  if (!root["streets"]) throw Bad{"'streets' is missing: which streets do the robots drive?", root.Mark()};
  c.streets = names(root["streets"], "streets");
  if (!root["robots"]) throw Bad{"'robots' is missing: a number (2 or more) or a list of names", root.Mark()};
  if (const YAML::Node r = root["robots"]; r.IsSequence()) {
    c.robots = names(r, "robots");
  } else {
    size_t n = integer<size_t>(r, "robots", 2, 64);
    for (size_t i = 1; i <= n; ++i) c.robots.push_back(fmt::format("robot{}", i));
  }
  {
    std::set<std::string> seen;
    for (const std::string& r : c.robots) {
      if (!valid_agent_name(r)) throw Bad{fmt::format("'robots': '{}' is not an agent name", r), root["robots"].Mark()};
      if (!seen.insert(r).second) throw Bad{fmt::format("'robots': '{}' is named twice", r), root["robots"].Mark()};
    }
    if (c.robots.size() < 2) throw Bad{"'robots': a fleet has at least 2 robots", root["robots"].Mark()};
  }
  if (auto n = root["rounds"]) c.rounds = integer<size_t>(n, "rounds", 1, 1000);
  if (auto l = root["logs"]) {
    if (!l.IsMap()) throw Bad{"'logs' wants per_street, conditions, frames, spacing", l.Mark()};
    check_keys(l, {"per_street", "conditions", "frames", "spacing"}, "'logs'");
    if (l["per_street"]) c.logs_per_street = integer<size_t>(l["per_street"], "logs.per_street", 1, 1000);
    if (l["conditions"]) c.conditions = names(l["conditions"], "logs.conditions");
    if (l["frames"]) c.frames = integer<size_t>(l["frames"], "logs.frames", 0, 100000);
    if (l["spacing"]) c.spacing = number(l["spacing"], "logs.spacing", 0.25, 20);
  }
  if (auto n = root["assignment"]) {
    std::string a = scalar<std::string>(n, "assignment");
    if (a == "permute") c.assignment = Assignment::permute;
    else if (a == "fixed") c.assignment = Assignment::fixed;
    else if (a == "random") c.assignment = Assignment::random;
    else throw Bad{fmt::format("'assignment': '{}' is not permute, fixed or random", a), n.Mark()};
  }
  std::vector<std::string> arms = {"ebn", "all"};
  if (auto n = root["arms"]) arms = names(n, "arms");
  std::set<std::string> seen_arms;
  for (const std::string& a : arms) {
    std::string base = a.substr(0, a.find(':'));
    const auto& known = known_arms();
    if (std::find(known.begin(), known.end(), base) == known.end())
      throw Bad{fmt::format("'arms': '{}' is not one of ebn, all, bandit-explore, bandit-exploit, "
                            "bandit-explore-exploit, central",
                            a),
                root["arms"].Mark()};
    if (!seen_arms.insert(a).second) throw Bad{fmt::format("'arms': '{}' is named twice", a), root["arms"].Mark()};
    c.arms.push_back({a, base == "ebn" ? "" : base});
  }
  if (auto n = root["choice"]) {
    c.choice = scalar<std::string>(n, "choice");
    if (c.choice != "memory" && c.choice != "inliers" && c.choice != "appearance")
      throw Bad{fmt::format("'choice': '{}' is not memory, inliers or appearance", c.choice), n.Mark()};
  }
  if (auto n = root["shopping"]) {
    c.shopping = scalar<std::string>(n, "shopping");
    if (c.shopping == "whole") c.shopping.clear();
    if (!c.shopping.empty() && c.shopping != "current" && c.shopping != "window" && c.shopping != "recommend")
      throw Bad{fmt::format("'shopping': '{}' is not whole, current, window or recommend", c.shopping), n.Mark()};
  }
  if (auto n = root["window"]) c.window = integer<unsigned>(n, "window", 0, 100);
  if (auto n = root["budget"]) c.budget = integer<size_t>(n, "budget", 1024, size_t(4) << 20);
  if (auto n = root["max_features"]) c.max_features = integer<unsigned>(n, "max_features", 0, 100000);
  if (auto n = root["epsilon"]) c.epsilon = number(n, "epsilon", 0, 1);
  if (auto n = root["exploit"]) {
    c.exploit = scalar<std::string>(n, "exploit");
    if (c.exploit != "tender" && c.exploit != "best-mean")
      throw Bad{fmt::format("'exploit': '{}' is not tender or best-mean", c.exploit), n.Mark()};
  }
  if (auto n = root["latency_ms"]) c.latency_ms = integer<unsigned>(n, "latency_ms", 0, 10000);
  if (auto n = root["netns"]) c.netns = scalar<bool>(n, "netns");
  if (auto h = root["hosts"]) {
    c.hosts = read_hosts(h, c.robots);
    if (c.netns) throw Bad{"'hosts' and 'netns: true' cannot both be given: robots are on hosts or in namespaces", h.Mark()};
  }
  if (auto n = root["trials"]) c.trials = integer<size_t>(n, "trials", 1, 1000);
  if (auto n = root["seed"]) c.seed = integer<uint64_t>(n, "seed", 0, uint64_t(1) << 53);
  if (auto ch = root["change"]) {
    if (!ch.IsMap()) throw Bad{"'change' wants robot, round and condition", ch.Mark()};
    check_keys(ch, {"robot", "round", "condition"}, "'change'");
    if (!ch["robot"]) throw Bad{"'change' names no robot", ch.Mark()};
    c.change_robot = scalar<std::string>(ch["robot"], "change.robot");
    if (std::find(c.robots.begin(), c.robots.end(), c.change_robot) == c.robots.end())
      throw Bad{fmt::format("'change.robot': '{}' is not one of the robots", c.change_robot), ch["robot"].Mark()};
    if (ch["round"]) c.change_round = integer<size_t>(ch["round"], "change.round", 0, 1000);
    if (ch["condition"]) c.change_condition = scalar<std::string>(ch["condition"], "change.condition");
  }
  return c;
}

}  // namespace

Result<Config> parse_config(std::string_view text, std::string_view source) {
  try {
    YAML::Node root = YAML::Load(std::string(text));
    return read(root);
  } catch (const Bad& b) {
    return Error(Code::invalid, "{}: {}: {}", source, where(b.mark), b.message);
  } catch (const YAML::Exception& e) {
    return Error(Code::invalid, "{}: {}: {}", source, where(e.mark), e.msg);
  }
}

}  // namespace xmap::fleet
