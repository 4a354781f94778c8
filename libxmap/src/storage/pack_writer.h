// Writes new objects into one git pack (version 2) with its .idx (version 2), as
// git fast-import does: one file, one fsync, visible all at once. Compression is a 30x lever
// on write speed and descriptors do not compress, so large blobs are stored (zlib level 0).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_set>
#include <vector>

#include "xmap/status.h"
#include "xmap/storage/repository.h"

struct z_stream_s;

namespace xmap {

enum class ObjectType : uint8_t { commit = 1, tree = 2, blob = 3 };

// The object id git gives `data` of `type`.
Oid hash_object(ObjectType type, std::string_view data);

class PackWriter {
 public:
  // `pack_dir` is objects/pack of the repository. `exists` tells whether the repository
  // already has an object, so that it is not written twice.
  // `durable` fsyncs the pack, its index and the directory before they become visible.
  PackWriter(std::string pack_dir, bool durable, std::function<bool(const Oid&)> exists);

  Oid add(ObjectType type, std::string_view data);
  // Adds an object whose id the caller has computed with hash_object.
  void add(ObjectType type, std::string_view data, const Oid& id);
  size_t count() const { return entries_.size(); }
  // Writes pack and index (nothing when empty), fsyncs them and the directory, renames them
  // into place. Returns the pack's base name through `name` when given.
  Status finish(std::string* name = nullptr);

 private:
  struct Entry {
    Oid id;
    uint64_t offset;
    uint32_t crc;
  };
  std::string pack_dir_;
  bool durable_;
  std::function<bool(const Oid&)> exists_;
  // Packed entries after the 12-byte header, one buffer each: no reallocation copies the
  // pack, and no buffer is zero-filled before zlib writes it.
  struct Chunk {
    std::unique_ptr<char[]> data;
    size_t size;
  };
  std::vector<Chunk> chunks_;
  uint64_t body_size_ = 0;
  std::vector<Entry> entries_;
  struct OidHash {
    size_t operator()(const Oid& o) const {
      size_t h;
      std::memcpy(&h, o.bytes.data(), sizeof h);
      return h;
    }
  };
  std::unordered_set<Oid, OidHash> seen_;
  // One deflate stream per level, reset between objects: a fresh stream per object (what
  // compress2 does) allocates and frees ~270 KB each time, and on small objects such as
  // trees that was a third of a merge's write time (perf, bench_merge).
  struct StreamEnd {
    void operator()(z_stream_s* z) const;
  };
  std::unique_ptr<z_stream_s, StreamEnd> streams_[2];
  z_stream_s& stream(int level);
};

}  // namespace xmap
