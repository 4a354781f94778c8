// bench_record: `xmap record --nodes FILE` against `git fast-import` of the same node blobs.
//
// Target: record at least 3x faster than fast-import. Also times record's stages in-process on
// the same input (read, parse, encode, hash, compress, crc32, pack checksum, write + fsync) to
// show where its time goes and how close it is to the disk's limit.
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <memory>

#include <fmt/format.h>

#include "../../libxmap/src/storage/pack_writer.h"  // xmap::hash_object (private)
#include "bench_util.h"
#include "xmap/hex.h"
#include "xmap/model/codec.h"
#include "xmap/model/jsonl.h"
#include "xmap/storage/repository.h"

namespace {

constexpr std::string_view kUsage =
    "usage: bench_record [NODES [DESCRIPTORS]] [--reps=N] [--xmap=PATH] [--keep]\n"
    "  NODES        nodes in the patch (default 1000)\n"
    "  DESCRIPTORS  ORB descriptors (32 random bytes) and keypoints per node (default 1000)\n"
    "  --reps=N     runs of each side, fresh repositories each time; median (default 5)\n"
    "Times `xmap record --nodes FILE` into a fresh `xmap init` repository against\n"
    "`git fast-import --quiet` of the same node blobs into a fresh `git init --bare`.\n"
    "Target: record >= 3x faster. Exit 0 PASS, 1 FAIL, 2 error.\n";

constexpr double kTarget = 3.0;

// The fast-import stream of the node blobs plus the `format` and `summary` blobs, under the
// paths xmap gives them, in one commit: its tree is byte for byte the state xmap records.
std::string fast_import_stream(const std::vector<xmap::Node>& nodes, const std::vector<std::string>& blobs) {
  std::string s;
  size_t total = 0;
  for (const auto& b : blobs) total += b.size() + 64;
  s.reserve(total + nodes.size() * 80);
  uint64_t bytes = 0;
  auto blob = [&](size_t mark, std::string_view data) {
    s += fmt::format("blob\nmark :{}\ndata {}\n", mark, data.size());
    s += data;
    s += '\n';
  };
  for (size_t i = 0; i < blobs.size(); ++i) {
    blob(i + 1, blobs[i]);
    bytes += blobs[i].size();
  }
  xmap::Format format;  // what `xmap init` writes by default
  xmap::Summary summary{nodes.size(), 0, 0, bytes};
  size_t format_mark = blobs.size() + 1, summary_mark = blobs.size() + 2;
  blob(format_mark, format.serialize());
  blob(summary_mark, summary.serialize());
  std::string message = "bench\n";
  s += fmt::format("commit refs/heads/main\ncommitter bench <bench@xmap> 0 +0000\ndata {}\n{}", message.size(),
                   message);
  for (size_t i = 0; i < nodes.size(); ++i)
    s += fmt::format("M 100644 :{} {}\n", i + 1, xmap::entry_path(format, xmap::EntryKind::node, nodes[i].id));
  s += fmt::format("M 100644 :{} format\nM 100644 :{} summary\n\n", format_mark, summary_mark);
  return s;
}

struct Stages {
  double read = 0, parse = 0, encode = 0, encode_to = 0, hash = 0, compress = 0, crc = 0, checksum = 0, write = 0;
  double touch = 0;  // first touch of as much fresh memory as there are node bytes
  size_t json_bytes = 0, node_bytes = 0, pack_bytes = 0;
  uint32_t sink = 0;  // keeps the checksums observable
};

// Record's stages, in-process, on the same file, each timed alone.
Stages time_stages(const std::string& jsonl_path, const std::string& scratch) {
  using bench::Clock;
  Stages st;
  // As `xmap record` reads its input (cli/cmd_record.cpp): reserved to the file's size plus the
  // parser's padding, read in 64 KiB blocks.
  Clock::time_point t0 = Clock::now();
  std::string text;
  {
    int fd = ::open(jsonl_path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throw bench::Error(fmt::format("open {}: {}", jsonl_path, std::strerror(errno)));
    struct stat sb {};
    if (::fstat(fd, &sb) == 0) text.reserve(size_t(sb.st_size) + xmap::kJsonPadding);
    char buf[1 << 16];
    for (;;) {
      ssize_t n = ::read(fd, buf, sizeof buf);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) throw bench::Error(fmt::format("read {}: {}", jsonl_path, std::strerror(errno)));
      if (n == 0) break;
      text.append(buf, size_t(n));
    }
    ::close(fd);
    text = xmap::make_padded(std::move(text));
  }
  st.read = bench::since(t0);
  st.json_bytes = text.size();

  t0 = Clock::now();
  auto parsed = xmap::parse_patch_jsonl(text, "nodes.jsonl", "bench");
  st.parse = bench::since(t0);
  if (!parsed.ok()) throw bench::Error("parse: " + parsed.status().message());

  // record_patch encodes each node with encode_to into one reused buffer; xmap::encode makes a
  // fresh string a node, which the later stages need.
  t0 = Clock::now();
  std::string buffer;
  for (const auto& ins : parsed->inserts) {
    buffer.clear();
    xmap::encode_to(ins.node, buffer);
    st.node_bytes += buffer.size();
  }
  st.encode_to = bench::since(t0);
  t0 = Clock::now();
  std::vector<std::string> blobs;
  blobs.reserve(parsed->inserts.size());
  for (const auto& ins : parsed->inserts) blobs.push_back(xmap::encode(ins.node));
  st.encode = bench::since(t0);

  t0 = Clock::now();
  std::vector<xmap::Oid> ids;
  ids.reserve(blobs.size());
  for (const auto& b : blobs) ids.push_back(xmap::hash_object(xmap::ObjectType::blob, b));
  st.hash = bench::since(t0);

  // As PackWriter::add: one uninitialised buffer an object, stored (level 0) above 4 KiB,
  // else level 1.
  struct Chunk {
    std::unique_ptr<char[]> data;
    size_t size;
  };
  std::vector<Chunk> chunks;
  chunks.reserve(blobs.size());
  t0 = Clock::now();
  for (const auto& b : blobs) {
    int level = b.size() > 4096 ? Z_NO_COMPRESSION : Z_BEST_SPEED;
    uLong bound = compressBound(b.size());
    Chunk c{std::unique_ptr<char[]>(new char[bound]), 0};
    uLongf out_len = bound;
    if (compress2(reinterpret_cast<Bytef*>(c.data.get()), &out_len, reinterpret_cast<const Bytef*>(b.data()),
                  b.size(), level) != Z_OK)
      throw bench::Error("compress2 failed");
    c.size = out_len;
    st.pack_bytes += out_len;
    chunks.push_back(std::move(c));
  }
  st.compress = bench::since(t0);

  t0 = Clock::now();
  uint32_t crc_all = 0;
  for (const Chunk& c : chunks)
    crc_all ^= static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(c.data.get()), uInt(c.size)));
  st.crc = bench::since(t0);

  t0 = Clock::now();
  xmap::Sha1Hasher hasher;
  for (const Chunk& c : chunks) hasher.update(c.data.get(), c.size);
  xmap::Sha1 sum = hasher.finish();
  st.checksum = bench::since(t0);

  // The disk's limit: one write of as many bytes from one buffer (filled before the clock).
  std::string body;
  body.reserve(st.pack_bytes);
  for (const Chunk& c : chunks) body.append(c.data.get(), c.size);
  chunks.clear();

  std::string path = scratch + "/write-test.pack";
  t0 = Clock::now();
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw bench::Error(fmt::format("open {}: {}", path, std::strerror(errno)));
  const char* p = body.data();
  size_t left = body.size();
  while (left) {
    ssize_t n = ::write(fd, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throw bench::Error(fmt::format("write {}: {}", path, std::strerror(errno)));
    p += n;
    left -= static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0) throw bench::Error(fmt::format("fsync {}: {}", path, std::strerror(errno)));
  ::close(fd);
  st.write = bench::since(t0);
  ::unlink(path.c_str());
  st.sink = crc_all ^ sum[0];

  // The machine's price of fresh memory: every stage above that fills new pages pays it.
  t0 = Clock::now();
  {
    void* m = ::mmap(nullptr, st.node_bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (m == MAP_FAILED) throw bench::Error(fmt::format("mmap: {}", std::strerror(errno)));
    auto* fresh = static_cast<volatile char*>(m);
    for (size_t i = 0; i < st.node_bytes; i += 4096) fresh[i] = 1;
    ::munmap(m, st.node_bytes);
  }
  st.touch = bench::since(t0);
  return st;
}

int run(int argc, char** argv) {
  bench::Args args = bench::parse_args(argc, argv, kUsage, 2);
  const uint64_t n_nodes = args.size(0, 1000);
  const uint32_t n_desc = static_cast<uint32_t>(args.size(1, 1000));
  const int reps = args.reps_or(5);
  const std::string xmap = bench::xmap_binary(args);
  bench::TempDir tmp(args.keep);
  bench::isolate_environment(tmp.path());

  // The input: nodes from a fixed seed, their JSON lines and their canonical blobs.
  std::mt19937_64 rng(0x786d6170);  // "xmap"
  std::vector<xmap::Node> nodes;
  nodes.reserve(n_nodes);
  std::string jsonl;
  std::vector<std::string> blobs;
  size_t node_bytes = 0;
  for (uint64_t i = 0; i < n_nodes; ++i) {
    nodes.push_back(bench::random_node(rng, 32, n_desc, true));
    bench::append_jsonl(nodes.back(), jsonl);
    blobs.push_back(xmap::encode(nodes.back()));
    node_bytes += blobs.back().size();
  }
  const std::string jsonl_path = tmp / "nodes.jsonl", stream_path = tmp / "nodes.fi";
  bench::write_file(jsonl_path, jsonl);
  std::string stream = fast_import_stream(nodes, blobs);
  bench::write_file(stream_path, stream);
  fmt::print("bench_record: {} nodes x {} ORB descriptors (32 B) + {} keypoints\n", n_nodes, n_desc, n_desc);
  fmt::print("  node blobs  {:>12} bytes ({:.1f} KB a node)\n", node_bytes, node_bytes / 1e3 / double(n_nodes));
  fmt::print("  JSON lines  {:>12} bytes\n", jsonl.size());
  fmt::print("  fast-import {:>12} bytes of stream\n", stream.size());
  fmt::print("  xmap: {}\n  {}", xmap, bench::run_ok({.argv = {"git", "--version"}, .capture = true}).out);
  jsonl.clear();
  jsonl.shrink_to_fit();
  stream.clear();
  stream.shrink_to_fit();

  std::vector<double> t_record, t_import;
  std::vector<Stages> runs;  // record's stages in-process, timed between the runs
  fmt::print("\n{:>4}  {:>16}  {:>18}\n", "run", "xmap record (s)", "git fast-import (s)");
  for (int r = 0; r < reps; ++r) {
    std::string xrepo = tmp / fmt::format("xmap-{}", r), grepo = tmp / fmt::format("git-{}.git", r);
    // Storage alone is measured: a map without a place vocabulary, whose tree fast-import rebuilds.
    bench::run_ok({.argv = {xmap, "init", "--vocabulary", "none", "--agent", "bench", xrepo}});
    bench::run_ok({.argv = {"git", "init", "--quiet", "--bare", grepo}});
    bench::RunResult rec = bench::run_ok({.argv = bench::xmap_argv(xmap, xrepo, {"record", "--nodes", jsonl_path})});
    bench::RunResult imp = bench::run_ok(
        {.argv = bench::git_argv(grepo, {"fast-import", "--quiet"}), .stdin_path = stream_path});
    t_record.push_back(rec.seconds);
    t_import.push_back(imp.seconds);
    runs.push_back(time_stages(jsonl_path, tmp.path()));
    fmt::print("{:>4}  {:>16.3f}  {:>18.3f}\n", r + 1, rec.seconds, imp.seconds);
    if (r == 0) {
      // Both sides stored the same bytes: the state xmap recorded is the tree fast-import made.
      std::string xs = bench::chomp(bench::run_ok({.argv = bench::xmap_argv(xmap, xrepo, {"state"}), .capture = true}).out);
      std::string gs = bench::chomp(
          bench::run_ok({.argv = bench::git_argv(grepo, {"rev-parse", "main^{tree}"}), .capture = true}).out);
      if (xs != gs) throw bench::Error(fmt::format("xmap state {} differs from fast-import tree {}", xs, gs));
      fmt::print("      (check: both trees are {})\n", xs.substr(0, 12));
    }
    if (!args.keep) {
      std::filesystem::remove_all(xrepo);
      std::filesystem::remove_all(grepo);
    }
  }
  double rec = bench::median(t_record), imp = bench::median(t_import);
  fmt::print("{:>4}  {:>16.3f}  {:>18.3f}\n", "med", rec, imp);
  fmt::print("      {:>10.1f} MB/s  {:>13.1f} MB/s   (node bytes / wall time)\n", bench::mb_per_s(double(node_bytes), rec),
             bench::mb_per_s(double(node_bytes), imp));

  // Where record's time goes: the library's stages in-process (median of the runs).
  auto med = [&](double Stages::*field) {
    std::vector<double> v;
    for (const auto& s : runs) v.push_back(s.*field);
    return bench::median(v);
  };
  const Stages& s0 = runs.front();
  struct Row {
    const char* name;
    double seconds;
    size_t bytes;
    const char* what;
  };
  std::vector<Row> rows{
      {"read input", med(&Stages::read), s0.json_bytes, "JSON"},
      {"parse (parse_patch_jsonl)", med(&Stages::parse), s0.json_bytes, "JSON"},
      {"encode (xmap::encode_to)", med(&Stages::encode_to), s0.node_bytes, "node"},
      {"hash (hash_object)", med(&Stages::hash), s0.node_bytes, "node"},
      {"compress (compress2, level 0)", med(&Stages::compress), s0.node_bytes, "node"},
      {"crc32 of entries", med(&Stages::crc), s0.pack_bytes, "pack"},
      {"pack checksum (SHA-1)", med(&Stages::checksum), s0.pack_bytes, "pack"},
      {"write + fsync (disk limit)", med(&Stages::write), s0.pack_bytes, "pack"},
  };
  double sum = 0;
  fmt::print("\nrecord's stages in-process, on the same file, timed after each run (median of {};\n"
             "MB = 10^6 bytes of the stage's input; share of the xmap record median):\n", reps);
  fmt::print("  {:<30} {:>9} {:>10} {:>7}\n", "stage", "seconds", "MB/s", "share");
  for (const Row& r : rows) sum += r.seconds;
  for (const Row& r : rows)
    fmt::print("  {:<30} {:>9.4f} {:>10.1f} {:>6.1f}%   ({} bytes)\n", r.name, r.seconds,
               bench::mb_per_s(double(r.bytes), r.seconds), 100 * r.seconds / rec, r.what);
  fmt::print("  {:<30} {:>9.4f} {:>10} {:>6.1f}%\n", "sum of stages", sum, "", 100 * sum / rec);
  fmt::print("  {:<30} {:>9.4f} {:>10} {:>6.1f}%   (process, repository, lookups, trees, .idx, ref; noise can make it < 0)\n",
             "rest of xmap record", rec - sum, "", 100 * (rec - sum) / rec);
  fmt::print("  {:<30} {:>9.4f} {:>10.1f} {:>6.1f}%\n", "xmap record (wall)", rec,
             bench::mb_per_s(double(node_bytes), rec), 100.0);
  fmt::print("  not in the sum:\n");
  fmt::print("  {:<30} {:>9.4f} {:>10.1f}           (a fresh string a node)\n", "encode (xmap::encode)",
             med(&Stages::encode), bench::mb_per_s(double(s0.node_bytes), med(&Stages::encode)));
  fmt::print("  {:<30} {:>9.4f} {:>10.1f}           (this machine's page-fault limit)\n", "first touch of fresh memory",
             med(&Stages::touch), bench::mb_per_s(double(s0.node_bytes), med(&Stages::touch)));

  double ratio = imp / rec;
  fmt::print("\nratio: git fast-import / xmap record = {:.2f}x (target >= {:.0f}x)\n", ratio, kTarget);
  fmt::print("ratio: xmap record / write+fsync limit = {:.2f}x\n", rec / med(&Stages::write));
  bool pass = ratio >= kTarget;
  fmt::print("{}: xmap record is {:.2f}x faster than git fast-import (target >= {:.0f}x)\n", pass ? "PASS" : "FAIL",
             ratio, kTarget);
  return pass ? bench::kExitPass : bench::kExitFail;
}

}  // namespace

int main(int argc, char** argv) { return bench::guarded_main(argc, argv, run); }
