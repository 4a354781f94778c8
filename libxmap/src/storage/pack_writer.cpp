#include "pack_writer.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "xmap/hex.h"

namespace xmap {
namespace {

const char* type_name(ObjectType t) {
  switch (t) {
    case ObjectType::commit: return "commit";
    case ObjectType::tree: return "tree";
    case ObjectType::blob: return "blob";
  }
  return "";
}

Status errno_status(std::string_view what, const std::string& path) {
  return Error(Code::io, "{} '{}': {}", what, path, std::strerror(errno));
}

Status write_all(int fd, const void* data, size_t size, const std::string& path) {
  const char* p = static_cast<const char*>(data);
  while (size) {
    ssize_t n = ::write(fd, p, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno_status("unable to write", path);
    }
    p += n;
    size -= size_t(n);
  }
  return Status::Ok();
}

// Writes `parts` to a new temporary file in `dir`, fsyncs it and renames it to `final_path`.
Status write_durably(const std::string& dir, const std::string& final_path,
                     const std::vector<std::string_view>& parts, bool durable) {
  std::string tmp = dir + "/tmp_xmap_XXXXXX";
  int fd = ::mkstemp(tmp.data());
  if (fd < 0) return errno_status("unable to create", tmp);
  Status s;
  // Coalesce small parts (trees, small nodes) into 1 MiB writes.
  std::string pending;
  for (std::string_view part : parts) {
    if (!s.ok()) break;
    if (part.size() < 65536) {
      pending.append(part);
      if (pending.size() < (1u << 20)) continue;
      part = {};
    }
    if (!pending.empty()) {
      s = write_all(fd, pending.data(), pending.size(), tmp);
      pending.clear();
    }
    if (s.ok() && !part.empty()) s = write_all(fd, part.data(), part.size(), tmp);
  }
  if (s.ok() && !pending.empty()) s = write_all(fd, pending.data(), pending.size(), tmp);
  if (s.ok() && durable && ::fsync(fd) != 0) s = errno_status("unable to fsync", tmp);
  if (s.ok() && ::fchmod(fd, 0444) != 0) s = errno_status("unable to chmod", tmp);
  if (::close(fd) != 0 && s.ok()) s = errno_status("unable to close", tmp);
  if (s.ok() && ::rename(tmp.c_str(), final_path.c_str()) != 0) s = errno_status("unable to rename", tmp);
  if (!s.ok()) ::unlink(tmp.c_str());
  return s;
}

void put_be32(std::string& out, uint32_t v) {
  char b[4] = {char(v >> 24), char(v >> 16), char(v >> 8), char(v)};
  out.append(b, 4);
}

}  // namespace

Oid hash_object(ObjectType type, std::string_view data) {
  char header[32];
  int n = std::snprintf(header, sizeof header, "%s %zu", type_name(type), data.size());
  Sha1Hasher h;
  h.update(header, size_t(n) + 1);  // including the NUL
  h.update(data.data(), data.size());
  Oid o;
  o.bytes = h.finish();
  return o;
}

PackWriter::PackWriter(std::string pack_dir, bool durable, std::function<bool(const Oid&)> exists)
    : pack_dir_(std::move(pack_dir)), durable_(durable), exists_(std::move(exists)) {}

void PackWriter::StreamEnd::operator()(z_stream_s* z) const {
  deflateEnd(z);
  delete z;
}

z_stream& PackWriter::stream(int level) {
  auto& s = streams_[level == Z_NO_COMPRESSION ? 0 : 1];
  if (!s) {
    auto z = std::make_unique<z_stream>();
    if (deflateInit(z.get(), level) != Z_OK) throw std::bad_alloc();
    s.reset(z.release());
  }
  return *s;
}

Oid PackWriter::add(ObjectType type, std::string_view data) {
  Oid id = hash_object(type, data);
  add(type, data, id);
  return id;
}

void PackWriter::add(ObjectType type, std::string_view data, const Oid& id) {
  if (!seen_.insert(id).second || exists_(id)) return;
  uLong bound = compressBound(data.size());
  Chunk chunk{std::unique_ptr<char[]>(new char[16 + bound]), 0};
  char* out = chunk.data.get();
  // Entry header: type and size, little-endian base-128 with the type in the first byte.
  uint64_t size = data.size();
  uint8_t c = static_cast<uint8_t>((uint8_t(type) << 4) | (size & 15));
  size >>= 4;
  size_t n = 0;
  while (size) {
    out[n++] = static_cast<char>(c | 0x80);
    c = size & 0x7f;
    size >>= 7;
  }
  out[n++] = static_cast<char>(c);
  // Descriptors do not compress, and trees hardly do (mostly 20-byte object ids: level 1 takes
  // a 2,755-byte fan-out tree to 2,295 bytes and a 64-byte leaf tree to 73, for 15 % of a
  // merge's time in perf); small nodes compress a little, cheaply.
  int level = type == ObjectType::tree || data.size() > 4096 ? Z_NO_COMPRESSION : Z_BEST_SPEED;
  z_stream& z = stream(level);
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  z.avail_in = uInt(data.size());
  z.next_out = reinterpret_cast<Bytef*>(out + n);
  z.avail_out = uInt(bound);
  int rc = deflate(&z, Z_FINISH);
  uLong out_len = z.total_out;
  if (deflateReset(&z) != Z_OK || rc != Z_STREAM_END) throw std::bad_alloc();  // the buffer is sized
  chunk.size = n + out_len;
  uint32_t crc = static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(out), uInt(chunk.size)));
  entries_.push_back({id, 12 + body_size_, crc});
  body_size_ += chunk.size;
  chunks_.push_back(std::move(chunk));
}

Status PackWriter::finish(std::string* name) {
  if (entries_.empty()) return Status::Ok();
  std::string header = "PACK";
  put_be32(header, 2);
  put_be32(header, static_cast<uint32_t>(entries_.size()));
  Sha1Hasher ph;
  ph.update(header.data(), header.size());
  for (const Chunk& c : chunks_) ph.update(c.data.get(), c.size);
  Sha1 pack_sum = ph.finish();
  std::string base = pack_dir_ + "/pack-" + to_hex(pack_sum);

  // Index v2: magic, version, fan-out, sorted ids, CRCs, offsets, large offsets, checksums.
  std::sort(entries_.begin(), entries_.end(), [](const Entry& a, const Entry& b) { return a.id < b.id; });
  std::string idx = "\377tOc";
  put_be32(idx, 2);
  size_t k = 0;
  for (int b = 0; b < 256; ++b) {
    while (k < entries_.size() && entries_[k].id.bytes[0] <= b) ++k;
    put_be32(idx, static_cast<uint32_t>(k));
  }
  for (const Entry& e : entries_) idx.append(reinterpret_cast<const char*>(e.id.bytes.data()), 20);
  for (const Entry& e : entries_) put_be32(idx, e.crc);
  std::vector<uint64_t> large;
  for (const Entry& e : entries_) {
    if (e.offset < 0x80000000ULL) {
      put_be32(idx, static_cast<uint32_t>(e.offset));
    } else {
      put_be32(idx, static_cast<uint32_t>(0x80000000u | large.size()));
      large.push_back(e.offset);
    }
  }
  for (uint64_t off : large) {
    put_be32(idx, static_cast<uint32_t>(off >> 32));
    put_be32(idx, static_cast<uint32_t>(off));
  }
  idx.append(reinterpret_cast<const char*>(pack_sum.data()), 20);
  Sha1 idx_sum = sha1(std::span(reinterpret_cast<const uint8_t*>(idx.data()), idx.size()));
  idx.append(reinterpret_cast<const char*>(idx_sum.data()), 20);

  std::string_view sum(reinterpret_cast<const char*>(pack_sum.data()), 20);
  // The pack lands before its index: readers find packs by their .idx.
  std::vector<std::string_view> pack_parts{header};
  for (const Chunk& c : chunks_) pack_parts.emplace_back(c.data.get(), c.size);
  pack_parts.push_back(sum);
  // A pack is named by its checksum: one that exists with its index holds these very objects.
  std::string pack_path = base + ".pack", idx_path = base + ".idx";
  bool had_pack = ::access(pack_path.c_str(), F_OK) == 0;
  if (!had_pack || ::access(idx_path.c_str(), F_OK) != 0) {
    XMAP_TRY(write_durably(pack_dir_, pack_path, pack_parts, durable_));
    if (Status s = write_durably(pack_dir_, idx_path, {std::string_view(idx)}, durable_); !s.ok()) {
      if (!had_pack) ::unlink(pack_path.c_str());  // no pack without its index
      return s;
    }
  }
  if (durable_) {
    int dfd = ::open(pack_dir_.c_str(), O_RDONLY | O_DIRECTORY);
    if (dfd < 0) return errno_status("unable to open", pack_dir_);
    int rc = ::fsync(dfd);
    ::close(dfd);
    if (rc != 0) return errno_status("unable to fsync", pack_dir_);
  }
  if (name) *name = base;
  chunks_.clear();
  body_size_ = 0;
  entries_.clear();
  return Status::Ok();
}

}  // namespace xmap
