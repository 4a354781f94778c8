#include "xmap/model/jsonl.h"

#include <simdjson.h>

#include <unordered_map>

#include "xmap/model/base64.h"
#include "xmap/model/codec.h"

namespace xmap {
namespace {

namespace od = simdjson::ondemand;
static_assert(kJsonPadding >= simdjson::SIMDJSON_PADDING);

// Parse errors carry a message; simdjson's own codes become text at the boundary.
struct ParseError {
  std::string message;
};

std::string sj(simdjson::error_code e) { return simdjson::error_message(e); }

template <typename T>
T take(simdjson::simdjson_result<T>&& r, std::string_view what) {
  T v;
  if (auto e = std::move(r).get(v)) throw ParseError{fmt::format("{}: {}", what, sj(e))};
  return v;
}

double number(od::value v, std::string_view what) {
  double d;
  if (auto e = v.get_double().get(d)) throw ParseError{fmt::format("{} must be a number ({})", what, sj(e))};
  return d;
}

std::string_view string(od::value v, std::string_view what) {
  std::string_view s;
  if (auto e = v.get_string().get(s)) throw ParseError{fmt::format("{} must be a string ({})", what, sj(e))};
  return s;
}

std::string_view base64_text(od::value v, std::string_view what) {
  od::raw_json_string raw;
  if (v.get_raw_json_string().get(raw)) throw ParseError{fmt::format("{} must be a string", what)};
  const char* begin = raw.raw();
  // The raw string ends at its closing quote: the on-demand parser already found it.
  const char* end = begin;
  while (*end != '"') {
    if (*end == '\\') throw ParseError{fmt::format("{} is not valid base64", what)};
    ++end;
  }
  return {begin, size_t(end - begin)};
}

Uuid uuid(od::value v, std::string_view what) {
  std::string_view s = string(v, what);
  auto u = Uuid::parse(s);
  if (!u) throw ParseError{fmt::format("bad uuid '{}' in {}", s, what)};
  return *u;
}

template <size_t N>
std::array<double, N> numbers(od::value v, std::string_view what) {
  std::array<double, N> out{};
  size_t i = 0;
  od::array a;
  if (v.get_array().get(a)) throw ParseError{fmt::format("{} must be an array of {} numbers", what, N)};
  for (auto el : a) {
    if (i == N) throw ParseError{fmt::format("{} must have {} numbers", what, N)};
    out[i++] = number(take(std::move(el), what), what);
  }
  if (i != N) throw ParseError{fmt::format("{} must have {} numbers", what, N)};
  return out;
}

// Tracks duplicate keys in one object: simdjson on-demand does not.
struct Seen {
  std::vector<std::string_view> keys;
  void add(std::string_view k) {
    for (auto s : keys)
      if (s == k) throw ParseError{fmt::format("duplicate field '{}'", k)};
    keys.push_back(k);
  }
};

std::string_view key_of(od::field& f) {
  std::string_view k;
  if (auto e = f.unescaped_key().get(k)) throw ParseError{fmt::format("bad key: {}", sj(e))};
  return k;
}

Pose pose_fields(std::optional<std::array<double, 3>> t, std::optional<std::array<double, 4>> q) {
  Pose p;
  if (t) p.translation = Eigen::Vector3d((*t)[0], (*t)[1], (*t)[2]);
  if (q) p.rotation = Eigen::Quaterniond((*q)[0], (*q)[1], (*q)[2], (*q)[3]);
  return p;
}

Edge parse_edge(od::value v) {
  od::object o;
  if (v.get_object().get(o)) throw ParseError{"an edge must be an object"};
  Edge e;
  bool has_to = false;
  std::optional<std::array<double, 3>> t;
  std::optional<std::array<double, 4>> q;
  Seen seen;
  for (auto field : o) {
    od::field f = take(std::move(field), "edge");
    std::string_view k = key_of(f);
    seen.add(k);
    if (k == "to") { e.to = uuid(f.value(), "edge 'to'"); has_to = true; }
    else if (k == "translation") t = numbers<3>(f.value(), "edge translation");
    else if (k == "rotation") q = numbers<4>(f.value(), "edge rotation");
    else if (k == "kind") {
      std::string_view s = string(f.value(), "edge kind");
      auto kind = parse_edge_kind(s);
      if (!kind) throw ParseError{fmt::format("unknown edge kind '{}' (odometry, localisation, merge)", s)};
      e.kind = *kind;
    } else if (k == "covariance") {
      auto c = numbers<36>(f.value(), "edge covariance");
      Eigen::Matrix<double, 6, 6> m;
      for (int r = 0; r < 6; ++r)
        for (int cc = 0; cc < 6; ++cc) m(r, cc) = c[size_t(r * 6 + cc)];
      e.covariance = m;
    } else {
      throw ParseError{fmt::format("unknown edge field '{}'", k)};
    }
  }
  if (!has_to) throw ParseError{"edge without 'to'"};
  e.pose = pose_fields(t, q);
  return e;
}

std::vector<Edge> parse_edges(od::value v) {
  od::array a;
  if (v.get_array().get(a)) throw ParseError{"'edges' must be an array"};
  std::vector<Edge> out;
  for (auto el : a) out.push_back(parse_edge(take(std::move(el), "edges")));
  return out;
}

void parse_node_field(Node& n, std::string_view k, od::value v, std::vector<uint32_t>& lm_index,
                      std::vector<Eigen::Vector3f>& lm_pos, bool& has_index) {
  if (k == "agent") n.agent = std::string(string(v, "agent"));
  else if (k == "t") n.time = number(v, "t");
  else if (k == "product") n.product = std::string(string(v, "product"));
  else if (k == "quality") {
    od::object o;
    if (v.get_object().get(o)) throw ParseError{"'quality' must be an object"};
    for (auto field : o) {
      od::field f = take(std::move(field), "quality");
      std::string key(key_of(f));
      double d = number(f.value(), "quality." + key);
      if (!n.quality.emplace(key, d).second) throw ParseError{fmt::format("duplicate quality key '{}'", key)};
    }
  } else if (k == "descriptors") {
    od::object o;
    if (v.get_object().get(o)) throw ParseError{"'descriptors' must be an object"};
    bool has_bytes = false, has_data = false;
    Seen seen;
    for (auto field : o) {
      od::field f = take(std::move(field), "descriptors");
      std::string_view dk = key_of(f);
      seen.add(dk);
      if (dk == "kind") n.descriptors.kind = std::string(string(f.value(), "descriptors.kind"));
      else if (dk == "bytes") {
        uint64_t b;
        if (f.value().get_uint64().get(b) || b == 0 || b > kMaxDescriptorSize)
          throw ParseError{fmt::format("descriptors.bytes must be an integer in 1..{}", kMaxDescriptorSize)};
        n.descriptors.size = static_cast<uint32_t>(b);
        has_bytes = true;
      } else if (dk == "data") {
        // Base64 has no escapes: read it in place rather than unescaping a copy.
        std::string_view s = base64_text(f.value(), "descriptors.data");
        if (!base64_decode(s, n.descriptors.data)) throw ParseError{"descriptors.data is not valid base64"};
        has_data = true;
      } else {
        throw ParseError{fmt::format("unknown descriptors field '{}'", dk)};
      }
    }
    if (!has_bytes || !has_data) throw ParseError{"descriptors need 'bytes' and 'data'"};
    if (n.descriptors.kind.empty()) n.descriptors.kind = "orb";
    if (n.descriptors.data.empty()) throw ParseError{"descriptors.data is empty"};
    if (n.descriptors.data.size() % n.descriptors.size)
      throw ParseError{fmt::format("descriptors.data is {} bytes, not a multiple of bytes={}",
                                   n.descriptors.data.size(), n.descriptors.size)};
  } else if (k == "keypoints") {
    od::array a;
    if (v.get_array().get(a)) throw ParseError{"'keypoints' must be an array"};
    for (auto el : a) {
      auto p = numbers<2>(take(std::move(el), "keypoints"), "keypoint");
      n.keypoints.emplace_back(static_cast<float>(p[0]), static_cast<float>(p[1]));
    }
  } else if (k == "landmarks") {
    od::array a;
    if (v.get_array().get(a)) throw ParseError{"'landmarks' must be an array"};
    for (auto el : a) {
      auto p = numbers<3>(take(std::move(el), "landmarks"), "landmark");
      lm_pos.emplace_back(static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2]));
    }
  } else if (k == "landmark_index") {
    od::array a;
    if (v.get_array().get(a)) throw ParseError{"'landmark_index' must be an array"};
    for (auto el : a) {
      uint64_t i;
      if (take(std::move(el), "landmark_index").get_uint64().get(i) || i > UINT32_MAX)
        throw ParseError{"landmark_index must hold non-negative integers"};
      lm_index.push_back(static_cast<uint32_t>(i));
    }
    has_index = true;
  } else if (k == "edges") {
    n.edges = parse_edges(v);
  } else {
    throw ParseError{fmt::format("unknown field '{}'", k)};
  }
}

// What one line held.
enum class LineKind { node, del, tombstone, visit, match };

struct LineResult {
  LineKind kind;
  Node node;
  Uuid id;
  Tombstone tomb;
  uint64_t count = 0;
  Uuid other;
  float score = 0;
  uint32_t inliers = 0;
};

LineResult parse_line(od::document& doc, std::string_view default_agent) {
  od::object o;
  if (auto e = doc.get_object().get(o)) {
    if (e == simdjson::INCORRECT_TYPE) throw ParseError{"a line must be a JSON object"};
    throw ParseError{fmt::format("malformed JSON ({})", sj(e))};
  }
  LineResult r{};
  r.kind = LineKind::node;
  bool has_id = false, has_delete = false, has_tomb = false, has_other = false, has_visit = false;
  bool has_match = false, has_agent = false;
  std::optional<uint64_t> count, inliers;
  std::optional<double> score;
  std::optional<Uuid> by;
  std::optional<std::array<double, 3>> t;
  std::optional<std::array<double, 4>> q;
  std::vector<uint32_t> lm_index;
  std::vector<Eigen::Vector3f> lm_pos;
  bool has_index = false;
  Seen seen;
  for (auto field : o) {
    od::field f = take(std::move(field), "line");
    std::string_view k = key_of(f);
    seen.add(k);
    if (k == "id") { r.node.id = uuid(f.value(), "'id'"); has_id = true; }
    else if (k == "delete") { r.id = uuid(f.value(), "'delete'"); has_delete = true; }
    else if (k == "tombstone") { r.id = uuid(f.value(), "'tombstone'"); has_tomb = true; }
    else if (k == "visit") { r.id = uuid(f.value(), "'visit'"); has_visit = true; }
    else if (k == "count") {
      uint64_t c;
      if (f.value().get_uint64().get(c) || c == 0 || c > (1ull << 40))
        throw ParseError{"'count' must be an integer from 1 to 2^40"};
      count = c;
    }
    else if (k == "match") {
      od::array a;
      if (f.value().get_array().get(a)) throw ParseError{"'match' must be an array of two node ids"};
      size_t n = 0;
      for (auto el : a) {
        Uuid u = uuid(take(std::move(el), "'match'"), "'match'");
        if (n == 0) r.id = u;
        else if (n == 1) r.other = u;
        ++n;
      }
      if (n != 2) throw ParseError{"'match' must be an array of two node ids"};
      has_match = true;
    }
    else if (k == "score") score = number(f.value(), "'score'");
    else if (k == "inliers") {
      uint64_t c;
      if (f.value().get_uint64().get(c) || c > UINT32_MAX) throw ParseError{"'inliers' must be an integer from 0 to 2^32-1"};
      inliers = c;
    }
    else if (k == "agent") {
      parse_node_field(r.node, k, f.value(), lm_index, lm_pos, has_index);
      has_agent = true;
    }
    else if (k == "superseded_by") by = uuid(f.value(), "'superseded_by'");
    else if (k == "translation") t = numbers<3>(f.value(), "translation");
    else if (k == "rotation") q = numbers<4>(f.value(), "rotation");
    else { parse_node_field(r.node, k, f.value(), lm_index, lm_pos, has_index); has_other = true; }
  }
  const char* trailing = nullptr;
  if (doc.current_location().get(trailing) == simdjson::SUCCESS)
    throw ParseError{"trailing content after the JSON object"};
  int kinds = int(has_id) + int(has_delete) + int(has_tomb) + int(has_visit) + int(has_match);
  if (kinds == 0) throw ParseError{"a line needs 'id', 'delete', 'tombstone', 'visit' or 'match'"};
  if (kinds > 1) throw ParseError{"a line has only one of 'id', 'delete', 'tombstone', 'visit' and 'match'"};
  if (count && !has_visit) throw ParseError{"'count' belongs on a 'visit' line"};
  if ((score || inliers) && !has_match) throw ParseError{"'score' and 'inliers' belong on a 'match' line"};
  if (has_visit) {
    if (has_other || by || t || q) throw ParseError{"a visit line has only 'visit', 'count' and 'agent'"};
    r.kind = LineKind::visit;
    r.count = count.value_or(1);
    return r;
  }
  if (has_match) {
    if (has_other || has_agent || by) throw ParseError{"a match line has only 'match', 'score', 'inliers', 'translation' and 'rotation'"};
    if (!score || !inliers) throw ParseError{"a match line needs 'score' and 'inliers'"};
    if (r.id == r.other) throw ParseError{"a node cannot match itself"};
    r.kind = LineKind::match;
    r.score = static_cast<float>(*score);
    r.inliers = static_cast<uint32_t>(*inliers);
    r.tomb.superseded = Tombstone::Supersession{r.other, pose_fields(t, q)};  // carries the pose
    return r;
  }
  if (has_agent && !has_id) throw ParseError{"'agent' belongs on a node or visit line"};
  bool tomb_fields = by || t || q;
  if (has_delete) {
    if (has_other || tomb_fields) throw ParseError{"a delete line has only 'delete'"};
    r.kind = LineKind::del;
    return r;
  }
  if (has_tomb) {
    if (has_other) throw ParseError{"a tombstone line has no node fields"};
    if (!by && tomb_fields) throw ParseError{"'translation' and 'rotation' need 'superseded_by'"};
    r.kind = LineKind::tombstone;
    r.tomb.id = r.id;
    if (by) r.tomb.superseded = Tombstone::Supersession{*by, pose_fields(t, q)};
    return r;
  }
  if (tomb_fields) throw ParseError{"node lines carry poses on their edges, not at top level"};
  if (r.node.agent.empty()) r.node.agent = std::string(default_agent);
  if (has_index) {
    if (lm_index.size() != lm_pos.size())
      throw ParseError{fmt::format("{} landmark_index entries for {} landmarks", lm_index.size(), lm_pos.size())};
  } else if (!lm_pos.empty()) {
    if (lm_pos.size() != r.node.keypoints.size())
      throw ParseError{fmt::format("{} landmarks for {} keypoints (give landmark_index for a subset)",
                                   lm_pos.size(), r.node.keypoints.size())};
    lm_index.resize(lm_pos.size());
    for (size_t i = 0; i < lm_index.size(); ++i) lm_index[i] = static_cast<uint32_t>(i);
  }
  for (size_t i = 0; i < lm_pos.size(); ++i) r.node.landmarks.push_back({lm_index[i], lm_pos[i]});
  return r;
}


void append_pose(const Pose& p, std::string& out) {
  out += fmt::format("\"translation\":[{},{},{}],\"rotation\":[{},{},{},{}]", p.translation.x(),
                     p.translation.y(), p.translation.z(), p.rotation.w(), p.rotation.x(),
                     p.rotation.y(), p.rotation.z());
}

void append_edges(const std::vector<Edge>& edges, std::string& out) {
  out += '[';
  for (size_t i = 0; i < edges.size(); ++i) {
    const Edge& e = edges[i];
    if (i) out += ',';
    out += fmt::format("{{\"to\":\"{}\",\"kind\":\"{}\",", e.to.to_string(), edge_kind_name(e.kind));
    append_pose(e.pose, out);
    if (e.covariance) {
      out += ",\"covariance\":[";
      for (int r = 0; r < 6; ++r)
        for (int c = 0; c < 6; ++c) out += fmt::format("{}{}", r || c ? "," : "", (*e.covariance)(r, c));
      out += ']';
    }
    out += '}';
  }
  out += ']';
}

}  // namespace

std::string make_padded(std::string s) {
  size_t n = s.size();
  s.resize(n + kJsonPadding, ' ');
  s.resize(n);  // capacity keeps the padding readable
  return s;
}

Result<PatchInput> parse_patch_jsonl(std::string_view text, std::string_view source,
                                     std::string_view default_agent) {
  PatchInput patch;
  od::parser parser;
  std::unordered_map<Uuid, size_t, UuidHash> seen;  // id -> line
  size_t line = 0, pos = 0;
  while (pos < text.size()) {
    ++line;
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view l = text.substr(pos, end - pos);
    size_t next = end + 1;
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
    size_t first = l.find_first_not_of(" \t");
    auto fail = [&](const std::string& msg) {
      return Status(Code::invalid, fmt::format("{}:{}: {}", source, line, msg));
    };
    if (first == std::string_view::npos) { pos = next; continue; }
    try {
      // The bytes after this line (the next lines, or the caller's padding) serve as padding.
      od::document doc;
      size_t allocated = text.size() - pos + kJsonPadding;
      if (auto e = parser.iterate(l.data(), l.size(), allocated).get(doc))
        throw ParseError{fmt::format("malformed JSON ({})", sj(e))};
      LineResult r = parse_line(doc, default_agent);
      Uuid id = r.kind == LineKind::node ? r.node.id : r.id;
      // Visits name a node once per agent and matches twice; the set-up of the patch checks them.
      if (r.kind != LineKind::visit && r.kind != LineKind::match) {
        auto [it, fresh] = seen.emplace(id, line);
        if (!fresh) return fail(fmt::format("duplicate id {} (first on line {})", id.to_string(), it->second));
      }
      switch (r.kind) {
        case LineKind::node: {
          Status s = canonicalize(r.node);
          if (!s.ok()) return fail(fmt::format("node {}: {}", id.to_string(), s.message()));
          patch.inserts.push_back({std::move(r.node), line});
          break;
        }
        case LineKind::del: patch.deletes.push_back({r.id, line}); break;
        case LineKind::visit: patch.visits.push_back({r.id, r.count, line, r.node.agent}); break;
        case LineKind::match: {
          Pose pose = r.tomb.superseded->pose;
          Status s = canonicalize_pose(pose);
          if (!s.ok()) return fail(fmt::format("match: {}", s.message()));
          if (!(r.score >= 0 && r.score <= 1)) return fail("match: 'score' must be in [0, 1]");
          patch.matches.push_back({r.id, r.other, r.score, r.inliers, pose, line});
          break;
        }
        case LineKind::tombstone: {
          Status s = canonicalize(r.tomb);
          if (!s.ok()) return fail(fmt::format("tombstone {}: {}", id.to_string(), s.message()));
          patch.tombstones.push_back({std::move(r.tomb), line});
          break;
        }
      }
    } catch (const ParseError& e) {
      return fail(e.message);
    } catch (const simdjson::simdjson_error& e) {
      return fail(fmt::format("malformed JSON ({})", e.what()));
    }
    pos = next;
  }
  return patch;
}

void append_json_string(std::string_view s, std::string& out) {
  out += '"';
  for (char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) out += fmt::format("\\u{:04x}", c);
        else out += c;
    }
  }
  out += '"';
}

void node_to_json(const Node& n, std::string& out) {
  out += fmt::format("{{\"id\":\"{}\",\"agent\":", n.id.to_string());
  append_json_string(n.agent, out);
  if (n.time) out += fmt::format(",\"t\":{}", *n.time);
  if (n.product) {
    out += ",\"product\":";
    append_json_string(*n.product, out);
  }
  if (!n.quality.empty()) {
    out += ",\"quality\":{";
    bool first = true;
    for (const auto& [k, v] : n.quality) {
      out += fmt::format("{}\"{}\":{}", first ? "" : ",", k, v);
      first = false;
    }
    out += '}';
  }
  if (!n.descriptors.kind.empty()) {
    out += fmt::format(",\"descriptors\":{{\"kind\":\"{}\",\"bytes\":{},\"data\":\"", n.descriptors.kind,
                       n.descriptors.size);
    base64_encode(n.descriptors.data, out);
    out += "\"}";
  }
  if (!n.keypoints.empty()) {
    out += ",\"keypoints\":[";
    for (size_t i = 0; i < n.keypoints.size(); ++i)
      out += fmt::format("{}[{},{}]", i ? "," : "", n.keypoints[i].x(), n.keypoints[i].y());
    out += ']';
  }
  if (!n.landmarks.empty()) {
    bool dense = n.landmarks.size() == n.keypoints.size();
    out += ",\"landmarks\":[";
    for (size_t i = 0; i < n.landmarks.size(); ++i) {
      const auto& p = n.landmarks[i].position;
      out += fmt::format("{}[{},{},{}]", i ? "," : "", p.x(), p.y(), p.z());
    }
    out += ']';
    if (!dense) {
      out += ",\"landmark_index\":[";
      for (size_t i = 0; i < n.landmarks.size(); ++i) out += fmt::format("{}{}", i ? "," : "", n.landmarks[i].keypoint);
      out += ']';
    }
  }
  if (!n.edges.empty()) {
    out += ",\"edges\":";
    append_edges(n.edges, out);
  }
  out += '}';
}

void match_to_json(const Uuid& id, const Match& m, std::string& out) {
  out += fmt::format("{{\"match\":[\"{}\",\"{}\"],\"score\":{},\"inliers\":{},", id.to_string(), m.other.to_string(),
                     m.score, m.inliers);
  append_pose(m.pose, out);
  out += '}';
}

void visit_to_json(const Uuid& id, const std::string& agent, uint64_t count, std::string& out) {
  out += fmt::format("{{\"visit\":\"{}\",\"agent\":", id.to_string());
  append_json_string(agent, out);
  out += fmt::format(",\"count\":{}}}", count);
}

void tombstone_to_json(const Tombstone& t, std::string& out) {
  out += fmt::format("{{\"tombstone\":\"{}\"", t.id.to_string());
  if (t.superseded) {
    out += fmt::format(",\"superseded_by\":\"{}\",", t.superseded->by.to_string());
    append_pose(t.superseded->pose, out);
  }
  out += '}';
}

}  // namespace xmap
