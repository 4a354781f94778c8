#include <algorithm>
#include <charconv>

#include "xmap/hex.h"
#include "xmap/storage/repository.h"

namespace xmap {

std::optional<Oid> Oid::parse(std::string_view hex) {
  Oid o;
  if (!from_hex(hex, o.bytes)) return std::nullopt;
  return o;
}

std::string Oid::hex() const { return to_hex(bytes); }

const char* choice_name(Choice c) {
  switch (c) {
    case Choice::inliers: return "inliers";
    case Choice::appearance: return "appearance";
    case Choice::memory: return "memory";
  }
  return "?";
}

std::optional<Choice> parse_choice(std::string_view name) {
  for (Choice c : {Choice::inliers, Choice::appearance, Choice::memory})
    if (name == choice_name(c)) return c;
  return std::nullopt;
}

const char* entry_dir(EntryKind kind) {
  switch (kind) {
    case EntryKind::node: return "nodes";
    case EntryKind::tombstone: return "tombstones";
    case EntryKind::superseded: return "superseded";
    case EntryKind::matches: return "matches";
    case EntryKind::memory: return "memory";
  }
  return "?";
}

std::optional<EntryKind> entry_kind_of_dir(std::string_view name) {
  for (EntryKind k : kEntryKinds)
    if (name == entry_dir(k)) return k;
  return std::nullopt;
}

std::string Format::serialize() const {
  std::string s = fmt::format("xmap-format {}\nfanout {}\nchoice {}\n", version, fanout, choice_name(choice));
  if (!features.empty()) s += fmt::format("features {}\n", features);
  if (vocabulary) s += fmt::format("vocabulary {}\n", vocabulary->hex());
  return s;
}

namespace {

// Reads "KEY VALUE\n" lines in a fixed order, exactly as serialize() writes them.
bool read_line(std::string_view& text, std::string_view key, uint64_t& value) {
  if (text.substr(0, key.size()) != key || text.size() <= key.size() || text[key.size()] != ' ')
    return false;
  text.remove_prefix(key.size() + 1);
  size_t nl = text.find('\n');
  if (nl == std::string_view::npos || nl == 0) return false;
  std::string_view num = text.substr(0, nl);
  if (num.size() > 1 && num[0] == '0') return false;  // canonical: no leading zeros
  auto [p, ec] = std::from_chars(num.data(), num.data() + num.size(), value);
  if (ec != std::errc() || p != num.data() + num.size()) return false;
  text.remove_prefix(nl + 1);
  return true;
}

}  // namespace

Result<Format> Format::parse(std::string_view text) {
  uint64_t version = 0, fanout = 0;
  if (!read_line(text, "xmap-format", version)) return Error(Code::corruption, "not an xmap format file");
  if (version != 1) return Error(Code::corruption, "unsupported xmap format version {}", version);
  if (!read_line(text, "fanout", fanout) || fanout > 3 || text.substr(0, 7) != "choice ")
    return Error(Code::corruption, "malformed xmap format file");
  text.remove_prefix(7);
  size_t nl = text.find('\n');
  std::optional<Choice> choice = nl == std::string_view::npos ? std::nullopt : parse_choice(text.substr(0, nl));
  if (!choice) return Error(Code::corruption, "malformed xmap format file");
  text.remove_prefix(nl + 1);
  Format f{static_cast<int>(version), static_cast<int>(fanout), *choice, {}, {}};
  // Optional lines, in this order: features (printable ASCII), vocabulary (an object id).
  auto optional_line = [&](std::string_view key) -> std::optional<std::string_view> {
    if (text.substr(0, key.size()) != key || text.size() <= key.size() || text[key.size()] != ' ') return std::nullopt;
    size_t end = text.find('\n');
    if (end == std::string_view::npos) return std::nullopt;
    std::string_view value = text.substr(key.size() + 1, end - key.size() - 1);
    text.remove_prefix(end + 1);
    return value;
  };
  if (auto v = optional_line("features")) {
    if (v->empty() || v->size() > 200 ||
        std::any_of(v->begin(), v->end(), [](char c) { return c < 0x20 || c > 0x7e; }))
      return Error(Code::corruption, "malformed features line in the xmap format file");
    f.features = std::string(*v);
  }
  if (auto v = optional_line("vocabulary")) {
    f.vocabulary = Oid::parse(*v);
    if (!f.vocabulary || v->size() != 40) return Error(Code::corruption, "malformed vocabulary line in the xmap format file");
  }
  if (!text.empty()) return Error(Code::corruption, "malformed xmap format file");
  return f;
}

std::string Summary::serialize() const {
  return fmt::format("nodes {}\nedges {}\ntombstones {}\nbytes {}\n", nodes, edges, tombstones, bytes);
}

Result<Summary> Summary::parse(std::string_view text) {
  Summary s;
  if (!read_line(text, "nodes", s.nodes) || !read_line(text, "edges", s.edges) ||
      !read_line(text, "tombstones", s.tombstones) || !read_line(text, "bytes", s.bytes) ||
      !text.empty())
    return Error(Code::corruption, "malformed summary");
  return s;
}

std::string CommitInfo::trailer(std::string_view key) const {
  size_t pos = 0;
  while (pos < message.size()) {
    size_t nl = message.find('\n', pos);
    if (nl == std::string::npos) nl = message.size();
    std::string_view line(message.data() + pos, nl - pos);
    if (line.size() > key.size() + 1 && line.substr(0, key.size()) == key && line[key.size()] == ':') {
      std::string_view v = line.substr(key.size() + 1);
      while (!v.empty() && v.front() == ' ') v.remove_prefix(1);
      return std::string(v);
    }
    pos = nl + 1;
  }
  return {};
}

std::string entry_path(const Format& format, EntryKind kind, const Uuid& id) {
  std::string path = entry_dir(kind);
  path += '/';
  Sha1 h = sha1(id.bytes);
  for (int i = 0; i < format.fanout; ++i) {
    path += to_hex(std::span<const uint8_t>(&h[size_t(i)], 1));
    path += '/';
  }
  path += id.to_string();
  return path;
}

}  // namespace xmap
