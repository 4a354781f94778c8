#include "xmap/fleet/cache.h"

#include <atomic>
#include <cstring>
#include <fstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "xmap/hex.h"
#include "xmap/rng.h"
#include "xmap/model/codec.h"
#include "xmap/vision/features.h"

namespace xmap::fleet {

namespace fs = std::filesystem;

namespace {

constexpr char kMagic[8] = {'X', 'F', 'L', 'O', 'G', '1', '\n', '\0'};

nlohmann::json pose_json(const Pose& p) {
  return {p.translation.x(), p.translation.y(), p.translation.z(), p.rotation.w(),
          p.rotation.x(),    p.rotation.y(),    p.rotation.z()};
}

Result<Pose> pose_of(const nlohmann::json& j) {
  if (!j.is_array() || j.size() != 7) return Error(Code::corruption, "a pose is not 7 numbers");
  for (const auto& v : j)
    if (!v.is_number()) return Error(Code::corruption, "a pose is not 7 numbers");
  Pose p;
  p.translation = {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()};
  p.rotation = Eigen::Quaterniond(j[3].get<double>(), j[4].get<double>(), j[5].get<double>(), j[6].get<double>());
  return p;
}

void put_u32(std::string& out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(char(v >> (8 * i)));
}

}  // namespace

vision::Intrinsics intrinsics_of(const world::Camera& c) {
  vision::Intrinsics k;
  k.fx = c.fx;
  k.fy = c.fy;
  k.cx = c.cx;
  k.cy = c.cy;
  k.width = c.width;
  k.height = c.height;
  k.calibrated = true;
  return k;
}

world::ForayOptions foray_options(const Config& config, const LogSpec& log) {
  world::ForayOptions o;
  o.street = log.street;
  o.condition = log.condition;
  o.seed = log.seed;
  o.spacing = config.spacing;
  o.frames = config.frames;
  return o;
}

Result<CachedLog> make_log(const world::World& world, const vision::Localiser& loc, const Config& config,
                           const LogSpec& log, unsigned threads) {
  XMAP_ASSIGN(world::Foray foray, world::plan_foray(world, foray_options(config, log)));
  world::Renderer renderer(world);
  const vision::Intrinsics k = intrinsics_of(renderer.camera());
  CachedLog out;
  out.spec = log;
  out.frames.resize(foray.frames.size());
  std::atomic<size_t> next{0};
  auto work = [&] {
    for (size_t i; (i = next++) < foray.frames.size();) {
      cv::Mat depth;
      cv::Mat gray = renderer.render(foray, i, &depth);
      vision::View v = loc.make_view(gray, k, &depth, nullptr);
      const world::ForayFrame& wf = foray.frames[i];
      CachedFrame& f = out.frames[i];
      f.name = wf.name;
      f.odometry = wf.odometry;
      f.world_from_camera = wf.world_from_camera;
      f.product = wf.product;
      f.along = wf.along;
      f.features.descriptors = vision::to_descriptors(v.features);
      f.features.keypoints = v.features.keypoints;
      for (uint32_t p = 0; p < v.points.size(); ++p) {
        const Eigen::Vector3f& x = v.points[p];
        if (std::isfinite(x.x()) && std::isfinite(x.y()) && std::isfinite(x.z()) && x.z() > 0)
          f.features.landmarks.push_back({p, x});
      }
      vision::set_node_intrinsics(f.features, k);
    }
  };
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  return out;
}

Status write_log(const CachedLog& log, const fs::path& file) {
  std::string out(kMagic, sizeof kMagic);
  nlohmann::json head = {{"id", log.spec.id},
                         {"street", log.spec.street},
                         {"condition", log.spec.condition},
                         {"seed", log.spec.seed},
                         {"frames", log.frames.size()}};
  std::string h = head.dump();
  put_u32(out, uint32_t(h.size()));
  out += h;
  for (const CachedFrame& f : log.frames) {
    nlohmann::json m = {{"name", f.name},
                        {"odometry", pose_json(f.odometry)},
                        {"truth", pose_json(f.world_from_camera)},
                        {"product", f.product},
                        {"along", f.along}};
    std::string ms = m.dump();
    Node n = f.features;
    n.id = Uuid{};
    n.id.bytes[15] = 1;  // placeholders: the codec wants an id and an agent
    n.agent = "cache";
    if (Status s = canonicalize(n); !s.ok()) return s.with_context("cached frame " + f.name + ": ");
    std::string ns = encode(n);
    put_u32(out, uint32_t(ms.size()));
    out += ms;
    put_u32(out, uint32_t(ns.size()));
    out += ns;
  }
  fs::path tmp = file;
  tmp += ".tmp";
  {
    std::ofstream o(tmp, std::ios::binary | std::ios::trunc);
    o.write(out.data(), std::streamsize(out.size()));
    if (!o) return Error(Code::io, "unable to write '{}'", tmp.string());
  }
  std::error_code ec;
  fs::rename(tmp, file, ec);
  if (ec) return Error(Code::io, "unable to write '{}': {}", file.string(), ec.message());
  return Status::Ok();
}

Result<CachedLog> read_log(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return Error(Code::not_found, "no cached log '{}'", file.string());
  std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  size_t at = 0;
  auto bad = [&](const char* what) { return Error(Code::corruption, "cached log '{}': {}", file.string(), what); };
  if (data.size() < sizeof kMagic || std::memcmp(data.data(), kMagic, sizeof kMagic) != 0) return bad("not a cached log");
  at = sizeof kMagic;
  auto chunk = [&](std::string_view& out) -> bool {
    if (data.size() - at < 4) return false;
    uint32_t n = 0;
    for (int i = 0; i < 4; ++i) n |= uint32_t(uint8_t(data[at + size_t(i)])) << (8 * i);
    at += 4;
    if (data.size() - at < n) return false;
    out = std::string_view(data).substr(at, n);
    at += n;
    return true;
  };
  std::string_view c;
  if (!chunk(c)) return bad("truncated");
  CachedLog log;
  size_t frames = 0;
  try {
    auto h = nlohmann::json::parse(c);
    log.spec.id = h.at("id").get<std::string>();
    log.spec.street = h.at("street").get<std::string>();
    log.spec.condition = h.at("condition").get<std::string>();
    log.spec.seed = h.at("seed").get<uint64_t>();
    frames = h.at("frames").get<size_t>();
    if (frames > 1000000) return bad("too many frames");
    for (size_t i = 0; i < frames; ++i) {
      CachedFrame f;
      if (!chunk(c)) return bad("truncated");
      auto m = nlohmann::json::parse(c);
      f.name = m.at("name").get<std::string>();
      XMAP_ASSIGN(f.odometry, pose_of(m.at("odometry")));
      XMAP_ASSIGN(f.world_from_camera, pose_of(m.at("truth")));
      f.product = m.at("product").get<std::string>();
      f.along = m.at("along").get<double>();
      if (!chunk(c)) return bad("truncated");
      auto n = decode_node(std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(c.data()), c.size()));
      if (!n.ok()) return n.status().with_context(fmt::format("cached log '{}', frame {}: ", file.string(), f.name));
      f.features = std::move(n).value();
      f.features.id = Uuid{};  // the placeholders write_log gave it: a cached frame has neither
      f.features.agent.clear();
      log.frames.push_back(std::move(f));
    }
  } catch (const nlohmann::json::exception& e) {
    return Error(Code::corruption, "cached log '{}': {}", file.string(), e.what());
  }
  if (at != data.size()) return bad("trailing bytes");
  return log;
}

vision::ForayFrame foray_frame(const CachedFrame& f, const vision::Localiser& loc, size_t index) {
  vision::ForayFrame out;
  out.view = vision::node_view(f.features, loc.vocabulary(), loc.params());
  out.name = f.name;
  if (index > 0) out.odometry = f.odometry;
  if (!f.product.empty()) out.product = f.product;
  out.time = double(index);
  vision::set_truth(out.quality, f.world_from_camera);
  return out;
}

std::string cache_key(const Config& c, const std::string& features, const std::string& vocabulary) {
  std::string text = fmt::format("world {} {}\nspacing {}\nframes {}\nfeatures {}\nvocabulary {}\n", c.world_seed,
                                 c.world_dir, c.spacing, c.frames, features, vocabulary);
  uint64_t h = seed_from(text);
  return fmt::format("{:016x}", h);
}

std::string log_file_name(const LogSpec& log) {
  return fmt::format("{}-{}-{:x}.xflog", log.id, log.condition, log.seed);
}

}  // namespace xmap::fleet
