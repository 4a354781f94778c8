#include "xmap/model/codec.h"

#include <algorithm>
#include <bit>
#include <tuple>
#include <cmath>
#include <cstring>

namespace xmap {
namespace {

constexpr uint8_t kNodeMagic[4] = {'X', 'M', 'N', 1};
constexpr uint8_t kTombMagic[4] = {'X', 'M', 'T', 1};
constexpr uint8_t kMatchMagic[4] = {'X', 'M', 'M', 1};
constexpr uint8_t kMemoryMagic[4] = {'X', 'M', 'C', 1};
constexpr size_t kMaxMatches = 1u << 16;
constexpr size_t kMaxVisitors = 1u << 12;

bool finite_nonneg_zero(double v) { return std::isfinite(v) && !(v == 0 && std::signbit(v)); }
bool finite_nonneg_zero(float v) { return std::isfinite(v) && !(v == 0 && std::signbit(v)); }

template <typename T>
Status fix_real(T& v, std::string_view what) {
  if (!std::isfinite(v)) return Error(Code::invalid, "{} is not finite", what);
  if (v == 0) v = 0;  // -0 -> +0
  return Status::Ok();
}

bool quaternion_sign_canonical(const Eigen::Quaterniond& q) {
  if (q.w() != 0) return q.w() > 0;
  if (q.x() != 0) return q.x() > 0;
  if (q.y() != 0) return q.y() > 0;
  return q.z() > 0;
}

bool valid_key(std::string_view s) {
  if (s.empty() || s.size() > kMaxQualityKey) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_';
  });
}

bool valid_kind(std::string_view s) {
  if (s.size() > kMaxDescriptorKind) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
  });
}

// Product labels are free text for people (street names), but one line of it.
bool valid_product(std::string_view s) {
  if (s.empty() || s.size() > kMaxProduct) return false;
  for (unsigned char c : s)
    if (c < 0x20 || c == 0x7f) return false;
  // Well-formed UTF-8.
  size_t i = 0;
  while (i < s.size()) {
    unsigned char c = static_cast<unsigned char>(s[i]);
    size_t n = c < 0x80 ? 1 : (c >> 5) == 6 ? 2 : (c >> 4) == 14 ? 3 : (c >> 3) == 30 ? 4 : 0;
    if (n == 0 || i + n > s.size()) return false;
    uint32_t cp = n == 1 ? c : n == 2 ? (c & 0x1f) : n == 3 ? (c & 0x0f) : (c & 0x07);
    for (size_t k = 1; k < n; ++k) {
      unsigned char d = static_cast<unsigned char>(s[i + k]);
      if ((d >> 6) != 2) return false;
      cp = cp << 6 | (d & 0x3f);
    }
    static constexpr uint32_t kMin[5] = {0, 0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return false;
    i += n;
  }
  return true;
}

Status canonicalize_edges(std::vector<Edge>& edges, const Uuid& self) {
  for (size_t i = 0; i < edges.size(); ++i) {
    Edge& e = edges[i];
    std::string ctx = fmt::format("edge to {}: ", e.to.to_string());
    if (e.to == self) return Error(Code::invalid, "edge from {} to itself", self.to_string());
    XMAP_TRY(canonicalize_pose(e.pose).with_context(ctx));
    if (e.covariance) {
      auto& c = *e.covariance;
      for (int r = 0; r < 6; ++r)
        for (int k = 0; k < 6; ++k) {
          XMAP_TRY(fix_real(c(r, k), ctx + "covariance"));
        }
      for (int r = 0; r < 6; ++r) {
        if (c(r, r) < 0) return Error(Code::invalid, "{}covariance diagonal is negative", ctx);
        for (int k = r + 1; k < 6; ++k)
          if (c(r, k) != c(k, r)) return Error(Code::invalid, "{}covariance is not symmetric", ctx);
      }
    }
  }
  std::sort(edges.begin(), edges.end(), [](const Edge& a, const Edge& b) {
    return std::tie(a.to, a.kind) < std::tie(b.to, b.kind);
  });
  for (size_t i = 1; i < edges.size(); ++i)
    if (edges[i].to == edges[i - 1].to && edges[i].kind == edges[i - 1].kind)
      return Error(Code::invalid, "duplicate {} edge to {}", edge_kind_name(edges[i].kind),
                   edges[i].to.to_string());
  return Status::Ok();
}

// ---- encoding ----

struct Writer {
  std::string& out;
  void bytes(const void* p, size_t n) { out.append(static_cast<const char*>(p), n); }
  void u8(uint8_t v) { out.push_back(static_cast<char>(v)); }
  template <typename T>
  void le(T v) {  // x86-64 and every platform we build on are little-endian
    static_assert(std::endian::native == std::endian::little);
    bytes(&v, sizeof v);
  }
  void str8(std::string_view s) { u8(static_cast<uint8_t>(s.size())); bytes(s.data(), s.size()); }
  void uuid(const Uuid& u) { bytes(u.bytes.data(), 16); }
  void pose(const Pose& p) {
    le(p.translation.x()); le(p.translation.y()); le(p.translation.z());
    le(p.rotation.w()); le(p.rotation.x()); le(p.rotation.y()); le(p.rotation.z());
  }
  void edges(const std::vector<Edge>& es) {
    le(static_cast<uint32_t>(es.size()));
    for (const Edge& e : es) {
      uuid(e.to);
      u8(static_cast<uint8_t>(e.kind));
      u8(e.covariance ? 1 : 0);
      pose(e.pose);
      if (e.covariance)
        for (int r = 0; r < 6; ++r)
          for (int k = r; k < 6; ++k) le((*e.covariance)(r, k));
    }
  }
};

// ---- decoding ----

struct Reader {
  std::span<const uint8_t> in;
  size_t pos = 0;
  std::string error;  // first failure; later reads are no-ops

  bool fail(std::string msg) {
    if (error.empty()) error = std::move(msg);
    pos = in.size();
    return false;
  }
  bool need(size_t n, const char* what) {
    if (!error.empty()) return false;
    if (in.size() - pos < n) return fail(fmt::format("truncated at {}", what));
    return true;
  }
  void bytes(void* p, size_t n, const char* what) {
    if (need(n, what)) { std::memcpy(p, in.data() + pos, n); pos += n; }
    else std::memset(p, 0, n);
  }
  uint8_t u8(const char* what) { uint8_t v = 0; bytes(&v, 1, what); return v; }
  template <typename T>
  T le(const char* what) { T v{}; bytes(&v, sizeof v, what); return v; }
  double real(const char* what) {
    double v = le<double>(what);
    if (error.empty() && !finite_nonneg_zero(v)) fail(fmt::format("{} is not a canonical real", what));
    return v;
  }
  float real32(const char* what) {
    float v = le<float>(what);
    if (error.empty() && !finite_nonneg_zero(v)) fail(fmt::format("{} is not a canonical real", what));
    return v;
  }
  std::string str(size_t n, const char* what) {
    std::string s;
    if (need(n, what)) { s.assign(reinterpret_cast<const char*>(in.data() + pos), n); pos += n; }
    return s;
  }
  Uuid uuid(const char* what) { Uuid u; bytes(u.bytes.data(), 16, what); return u; }
  Pose pose() {
    Pose p;
    p.translation.x() = real("bad pose: translation");
    p.translation.y() = real("bad pose: translation");
    p.translation.z() = real("bad pose: translation");
    double w = real("bad pose: rotation"), x = real("bad pose: rotation"), y = real("bad pose: rotation"),
           z = real("bad pose: rotation");
    p.rotation = Eigen::Quaterniond(w, x, y, z);
    if (error.empty()) {
      if (std::abs(p.rotation.norm() - 1) > kUnitTolerance) fail("bad pose: rotation is not a unit quaternion");
      else if (!quaternion_sign_canonical(p.rotation)) fail("bad pose: rotation sign is not canonical");
    }
    return p;
  }
  std::vector<Edge> edges(const Uuid& self) {
    uint32_t n = le<uint32_t>("edge count");
    std::vector<Edge> es;
    // Each edge is at least 74 bytes: a hostile count cannot make us allocate more than the blob.
    if (error.empty() && n > (in.size() - pos) / 74) { fail("edge count exceeds blob"); return es; }
    es.reserve(n);
    for (uint32_t i = 0; i < n && error.empty(); ++i) {
      Edge e;
      e.to = uuid("edge target");
      uint8_t kind = u8("edge kind");
      if (kind > 2) fail("unknown edge kind");
      e.kind = static_cast<EdgeKind>(kind);
      uint8_t has_cov = u8("covariance flag");
      if (has_cov > 1) fail("bad covariance flag");
      e.pose = pose();
      if (has_cov == 1) {
        Eigen::Matrix<double, 6, 6> c;
        for (int r = 0; r < 6; ++r)
          for (int k = r; k < 6; ++k) c(r, k) = c(k, r) = real("bad pose: covariance");
        for (int r = 0; r < 6; ++r)
          if (c(r, r) < 0) fail("bad pose: covariance diagonal is negative");
        e.covariance = c;
      }
      if (e.to == self) fail("edge to the node itself");
      if (!es.empty() && !(std::tie(es.back().to, es.back().kind) < std::tie(e.to, e.kind)))
        fail("edges are not strictly sorted");
      es.push_back(std::move(e));
    }
    return es;
  }
};

}  // namespace

bool valid_agent_name(std::string_view s) {
  if (s.empty() || s.size() > kMaxAgentName) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
           c == '.' || c == '_' || c == '-';
  });
}

Status canonicalize_pose(Pose& p) {
  for (int i = 0; i < 3; ++i) XMAP_TRY(fix_real(p.translation[i], "translation"));
  for (int i = 0; i < 4; ++i) XMAP_TRY(fix_real(p.rotation.coeffs()[i], "rotation"));
  double norm = p.rotation.norm();
  if (std::abs(norm - 1) > kUnitTolerance)
    return Error(Code::invalid, "rotation is not a unit quaternion (norm {})", norm);
  if (!quaternion_sign_canonical(p.rotation)) {
    p.rotation.coeffs() = -p.rotation.coeffs();
    for (int i = 0; i < 4; ++i) XMAP_TRY(fix_real(p.rotation.coeffs()[i], "rotation"));
  }
  return Status::Ok();
}

Status canonicalize(Node& n) {
  if (!valid_agent_name(n.agent))
    return Error(Code::invalid, "bad agent name '{}' (want [A-Za-z0-9._-]{{1,64}})", n.agent);
  if (n.time) XMAP_TRY(fix_real(*n.time, "t"));
  if (n.product && !valid_product(*n.product))
    return Error(Code::invalid, "bad product label (1..{} bytes of UTF-8, no control characters)",
                 kMaxProduct);
  if (n.quality.size() > kMaxQuality)
    return Error(Code::invalid, "too many quality figures ({} > {})", n.quality.size(), kMaxQuality);
  for (auto& [k, v] : n.quality) {
    if (!valid_key(k)) return Error(Code::invalid, "bad quality key '{}' (want [a-z0-9_]{{1,32}})", k);
    XMAP_TRY(fix_real(v, "quality." + k));
  }
  Descriptors& d = n.descriptors;
  if (!valid_kind(d.kind)) return Error(Code::invalid, "bad descriptor kind '{}'", d.kind);
  if (d.kind.empty()) {
    if (d.size || !d.data.empty()) return Error(Code::invalid, "descriptor data without a kind");
  } else {
    if (d.size < 1 || d.size > kMaxDescriptorSize)
      return Error(Code::invalid, "descriptor size {} out of range 1..{}", d.size, kMaxDescriptorSize);
    if (d.data.empty()) return Error(Code::invalid, "descriptor kind '{}' without data", d.kind);
    if (d.data.size() % d.size)
      return Error(Code::invalid, "descriptor data is {} bytes, not a multiple of {}", d.data.size(), d.size);
  }
  if (!n.keypoints.empty() && n.keypoints.size() != d.count())
    return Error(Code::invalid, "{} keypoints for {} descriptors", n.keypoints.size(), d.count());
  for (auto& kp : n.keypoints) {
    XMAP_TRY(fix_real(kp.x(), "keypoint"));
    XMAP_TRY(fix_real(kp.y(), "keypoint"));
  }
  for (size_t i = 0; i < n.landmarks.size(); ++i) {
    Landmark& l = n.landmarks[i];
    if (l.keypoint >= n.keypoints.size())
      return Error(Code::invalid, "landmark {} refers to keypoint {} of {}", i, l.keypoint, n.keypoints.size());
    if (i && l.keypoint <= n.landmarks[i - 1].keypoint)
      return Error(Code::invalid, "landmark keypoint indexes are not strictly increasing");
    for (int k = 0; k < 3; ++k) XMAP_TRY(fix_real(l.position[k], "landmark"));
  }
  return canonicalize_edges(n.edges, n.id);
}

Status canonicalize(Tombstone& t) {
  if (!t.superseded) return Status::Ok();
  if (t.superseded->by == t.id) return Error(Code::invalid, "node superseded by itself");
  return canonicalize_pose(t.superseded->pose).with_context("supersession: ");
}

Status canonicalize(MatchList& m) {
  if (m.matches.empty()) return Error(Code::invalid, "empty match list");
  if (m.matches.size() > kMaxMatches) return Error(Code::invalid, "more than {} matches", kMaxMatches);
  for (Match& x : m.matches) {
    if (x.other == m.id) return Error(Code::invalid, "node matched with itself");
    XMAP_TRY(fix_real(x.score, "match score"));
    if (x.score < 0 || x.score > 1) return Error(Code::invalid, "match score {} outside [0, 1]", x.score);
    XMAP_TRY(canonicalize_pose(x.pose).with_context("match pose: "));
  }
  std::sort(m.matches.begin(), m.matches.end(), [](const Match& a, const Match& b) { return a.other < b.other; });
  for (size_t i = 1; i < m.matches.size(); ++i)
    if (m.matches[i].other == m.matches[i - 1].other)
      return Error(Code::invalid, "two matches with {}", m.matches[i].other.to_string());
  return Status::Ok();
}

Status canonicalize(PathMemory& m) {
  if (m.visits.empty()) return Error(Code::invalid, "empty path memory");
  if (m.visits.size() > kMaxVisitors) return Error(Code::invalid, "more than {} agents in path memory", kMaxVisitors);
  for (const auto& [agent, n] : m.visits) {
    if (!valid_agent_name(agent)) return Error(Code::invalid, "bad agent name '{}' in path memory", agent);
    if (n == 0) return Error(Code::invalid, "zero visit count for agent '{}'", agent);
  }
  return Status::Ok();
}

Pose inverse(const Pose& p) {
  Pose out;
  out.rotation = p.rotation.conjugate();
  out.translation = -(out.rotation * p.translation);
  (void)canonicalize_pose(out);
  return out;
}

Pose compose(const Pose& a, const Pose& b) {
  Pose out;
  out.rotation = (a.rotation * b.rotation).normalized();
  out.translation = a.rotation * b.translation + a.translation;
  (void)canonicalize_pose(out);
  return out;
}

void encode_to(const Node& n, std::string& out) {
  Writer w{out};
  w.bytes(kNodeMagic, 4);
  w.uuid(n.id);
  w.u8(static_cast<uint8_t>((n.time ? 1 : 0) | (n.product ? 2 : 0)));
  w.str8(n.agent);
  if (n.time) w.le(*n.time);
  if (n.product) {
    w.le(static_cast<uint16_t>(n.product->size()));
    w.bytes(n.product->data(), n.product->size());
  }
  w.le(static_cast<uint16_t>(n.quality.size()));
  for (const auto& [k, v] : n.quality) {
    w.str8(k);
    w.le(v);
  }
  w.str8(n.descriptors.kind);
  w.le(n.descriptors.size);
  w.le(n.descriptors.count());
  w.bytes(n.descriptors.data.data(), n.descriptors.data.size());
  w.le(static_cast<uint32_t>(n.keypoints.size()));
  for (const auto& kp : n.keypoints) {
    w.le(kp.x());
    w.le(kp.y());
  }
  w.le(static_cast<uint32_t>(n.landmarks.size()));
  for (const auto& l : n.landmarks) {
    w.le(l.keypoint);
    w.le(l.position.x()); w.le(l.position.y()); w.le(l.position.z());
  }
  w.edges(n.edges);
}

std::string encode(const Node& n) {
  std::string out;
  out.reserve(64 + n.descriptors.data.size() + n.keypoints.size() * 8 + n.edges.size() * 74);
  encode_to(n, out);
  return out;
}

std::string encode(const Tombstone& t) {
  std::string out;
  Writer w{out};
  w.bytes(kTombMagic, 4);
  w.uuid(t.id);
  w.u8(t.superseded ? 1 : 0);
  if (t.superseded) {
    w.uuid(t.superseded->by);
    w.pose(t.superseded->pose);
  }
  return out;
}

std::string encode(const MatchList& m) {
  std::string out;
  Writer w{out};
  w.bytes(kMatchMagic, 4);
  w.uuid(m.id);
  w.le(static_cast<uint32_t>(m.matches.size()));
  for (const Match& x : m.matches) {
    w.uuid(x.other);
    w.le(x.score);
    w.le(x.inliers);
    w.pose(x.pose);
  }
  return out;
}

std::string encode(const PathMemory& m) {
  std::string out;
  Writer w{out};
  w.bytes(kMemoryMagic, 4);
  w.uuid(m.id);
  w.le(static_cast<uint32_t>(m.visits.size()));
  for (const auto& [agent, n] : m.visits) {
    w.str8(agent);
    w.le(n);
  }
  return out;
}

Result<Node> decode_node(std::span<const uint8_t> bytes) {
  if (bytes.size() > kMaxNodeBlob) return Error(Code::corruption, "node blob of {} bytes exceeds the limit", bytes.size());
  Reader r{bytes, 0, {}};
  uint8_t magic[4];
  r.bytes(magic, 4, "magic");
  if (r.error.empty() && std::memcmp(magic, kNodeMagic, 4) != 0) r.fail("not a version-1 node blob");
  Node n;
  n.id = r.uuid("id");
  uint8_t flags = r.u8("flags");
  if (flags & ~3u) r.fail("unknown flags");
  uint8_t alen = r.u8("agent");
  n.agent = r.str(alen, "agent");
  if (r.error.empty() && !valid_agent_name(n.agent)) r.fail("bad agent name");
  if (flags & 1) n.time = r.real("t");
  if (flags & 2) {
    uint16_t plen = r.le<uint16_t>("product");
    n.product = r.str(plen, "product");
    if (r.error.empty() && !valid_product(*n.product)) r.fail("bad product label");
  }
  uint16_t nq = r.le<uint16_t>("quality count");
  if (nq > kMaxQuality) r.fail("too many quality figures");
  std::string prev;
  for (uint16_t i = 0; i < nq && r.error.empty(); ++i) {
    uint8_t klen = r.u8("quality key");
    std::string k = r.str(klen, "quality key");
    double v = r.real("quality value");
    if (r.error.empty() && !valid_key(k)) r.fail("bad quality key");
    if (r.error.empty() && i && !(prev < k)) r.fail("quality keys are not strictly sorted");
    n.quality.emplace_hint(n.quality.end(), k, v);
    prev = std::move(k);
  }
  uint8_t klen = r.u8("descriptor kind");
  n.descriptors.kind = r.str(klen, "descriptor kind");
  if (r.error.empty() && !valid_kind(n.descriptors.kind)) r.fail("bad descriptor kind");
  n.descriptors.size = r.le<uint32_t>("descriptor size");
  uint32_t count = r.le<uint32_t>("descriptor count");
  if (r.error.empty()) {
    if (n.descriptors.kind.empty()) {
      if (n.descriptors.size || count) r.fail("descriptor data without a kind");
    } else if (n.descriptors.size < 1 || n.descriptors.size > kMaxDescriptorSize || count == 0) {
      r.fail("bad descriptor size or count");
    }
  }
  uint64_t dbytes = uint64_t(n.descriptors.size) * count;
  if (r.need(dbytes, "descriptor data")) {
    n.descriptors.data.assign(bytes.data() + r.pos, bytes.data() + r.pos + dbytes);
    r.pos += dbytes;
  }
  uint32_t nk = r.le<uint32_t>("keypoint count");
  if (r.error.empty() && nk != 0 && nk != count) r.fail("keypoint count differs from descriptor count");
  if (r.need(uint64_t(nk) * 8, "keypoints")) {
    n.keypoints.resize(nk);
    for (uint32_t i = 0; i < nk; ++i) {
      n.keypoints[i].x() = r.real32("keypoint");
      n.keypoints[i].y() = r.real32("keypoint");
    }
  }
  uint32_t nl = r.le<uint32_t>("landmark count");
  if (r.error.empty() && nl > nk) r.fail("more landmarks than keypoints");
  if (r.need(uint64_t(nl) * 16, "landmarks")) {
    n.landmarks.resize(nl);
    for (uint32_t i = 0; i < nl; ++i) {
      Landmark& l = n.landmarks[i];
      l.keypoint = r.le<uint32_t>("landmark");
      if (r.error.empty() && (l.keypoint >= nk || (i && l.keypoint <= n.landmarks[i - 1].keypoint)))
        r.fail("landmark keypoint indexes are not strictly increasing keypoints");
      for (int k = 0; k < 3; ++k) l.position[k] = r.real32("landmark");
    }
  }
  n.edges = r.edges(n.id);
  if (r.error.empty() && r.pos != bytes.size()) r.fail("trailing bytes");
  if (!r.error.empty()) return Status(Code::corruption, r.error);
  return n;
}

Result<Tombstone> decode_tombstone(std::span<const uint8_t> bytes) {
  if (bytes.size() > kMaxNodeBlob) return Error(Code::corruption, "tombstone of {} bytes exceeds the limit", bytes.size());
  Reader r{bytes, 0, {}};
  uint8_t magic[4];
  r.bytes(magic, 4, "magic");
  if (r.error.empty() && std::memcmp(magic, kTombMagic, 4) != 0) r.fail("not a version-1 tombstone");
  Tombstone t;
  t.id = r.uuid("id");
  uint8_t kind = r.u8("kind");
  if (kind > 1) r.fail("unknown tombstone kind");
  if (kind == 1 && r.error.empty()) {
    Tombstone::Supersession s;
    s.by = r.uuid("superseded by");
    if (r.error.empty() && s.by == t.id) r.fail("node superseded by itself");
    s.pose = r.pose();
    t.superseded = std::move(s);
  }
  if (r.error.empty() && r.pos != bytes.size()) r.fail("trailing bytes");
  if (!r.error.empty()) return Status(Code::corruption, r.error);
  return t;
}

Result<MatchList> decode_matches(std::span<const uint8_t> bytes) {
  if (bytes.size() > kMaxNodeBlob) return Error(Code::corruption, "match list of {} bytes exceeds the limit", bytes.size());
  Reader r{bytes, 0, {}};
  uint8_t magic[4];
  r.bytes(magic, 4, "magic");
  if (r.error.empty() && std::memcmp(magic, kMatchMagic, 4) != 0) r.fail("not a version-1 match list");
  MatchList m;
  m.id = r.uuid("id");
  uint32_t n = r.le<uint32_t>("match count");
  if (r.error.empty() && (n == 0 || n > kMaxMatches || n > (bytes.size() - r.pos) / 80))
    r.fail("bad match count");
  for (uint32_t i = 0; i < n && r.error.empty(); ++i) {
    Match x;
    x.other = r.uuid("match");
    x.score = r.real32("match score");
    if (r.error.empty() && (x.score < 0 || x.score > 1)) r.fail("match score outside [0, 1]");
    x.inliers = r.le<uint32_t>("match inliers");
    x.pose = r.pose();
    if (r.error.empty() && x.other == m.id) r.fail("node matched with itself");
    if (r.error.empty() && !m.matches.empty() && !(m.matches.back().other < x.other))
      r.fail("matches are not strictly sorted");
    m.matches.push_back(x);
  }
  if (r.error.empty() && r.pos != bytes.size()) r.fail("trailing bytes");
  if (!r.error.empty()) return Status(Code::corruption, r.error);
  return m;
}

Result<PathMemory> decode_memory(std::span<const uint8_t> bytes) {
  if (bytes.size() > kMaxNodeBlob) return Error(Code::corruption, "path memory of {} bytes exceeds the limit", bytes.size());
  Reader r{bytes, 0, {}};
  uint8_t magic[4];
  r.bytes(magic, 4, "magic");
  if (r.error.empty() && std::memcmp(magic, kMemoryMagic, 4) != 0) r.fail("not a version-1 path memory");
  PathMemory m;
  m.id = r.uuid("id");
  uint32_t n = r.le<uint32_t>("agent count");
  if (r.error.empty() && (n == 0 || n > kMaxVisitors || n > (bytes.size() - r.pos) / 10)) r.fail("bad agent count");
  std::string prev;
  for (uint32_t i = 0; i < n && r.error.empty(); ++i) {
    uint8_t alen = r.u8("agent");
    std::string agent = r.str(alen, "agent");
    uint64_t count = r.le<uint64_t>("visit count");
    if (r.error.empty() && !valid_agent_name(agent)) r.fail("bad agent name");
    if (r.error.empty() && count == 0) r.fail("zero visit count");
    if (r.error.empty() && i && !(prev < agent)) r.fail("agents are not strictly sorted");
    m.visits.emplace_hint(m.visits.end(), agent, count);
    prev = std::move(agent);
  }
  if (r.error.empty() && r.pos != bytes.size()) r.fail("trailing bytes");
  if (!r.error.empty()) return Status(Code::corruption, r.error);
  return m;
}

}  // namespace xmap
