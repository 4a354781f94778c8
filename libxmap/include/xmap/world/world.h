// The street world: a test bench standing in for the Oxford RobotCar logs. A network of
// straight streets (Table I of the paper by default) lined with planar facades textured with
// crops, tilings and mixtures of real photographs. A camera moving along a street sees each
// plane through its homography, so frames are rendered exactly with cv::warpPerspective, with
// ground-truth poses and depth. Everything is a pure function of the seeds: the same world
// seed, condition and foray seed give the same bytes on any machine and any thread count.
//
// Frames: world x, y on the ground, z up. Camera as OpenCV: x right, y down, z forward.
// Poses are xmap::Pose (p_target = rotation * p_source + translation).
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "xmap/model/node.h"
#include "xmap/status.h"

namespace xmap::world {

// A pinhole camera without distortion. The defaults are the frames the localiser expects.
struct Camera {
  int width = 640;
  int height = 480;
  double fx = 500, fy = 500, cx = 319.5, cy = 239.5;
  cv::Matx33d K() const { return {fx, 0, cx, 0, fy, cy, 0, 0, 1}; }
};

// Height of the camera's optical centre above the road, metres.
inline constexpr double kCameraHeight = 1.5;

// One catalogue entry: a street and how many stock items (products) its length is split into.
struct StreetSpec {
  std::string name;
  int items = 0;
  double length = 0;  // metres
  bool operator==(const StreetSpec&) const = default;
};

// Table I of the paper: ST-ANNES 12/143 m, BEVINGTON 15/180, ..., MATERIALS 24/300.
std::vector<StreetSpec> table_one();

// Parses a catalogue: one `NAME ITEMS LENGTH` line per street (NAME without spaces or '/',
// ITEMS a positive integer, LENGTH metres in [20, 5000]); blank lines and lines starting
// with '#' are ignored. Code::invalid, naming `source` and the line, for anything else, for a
// duplicate name, or for no street at all.
Result<std::vector<StreetSpec>> parse_catalogue(std::string_view text, std::string_view source);

// A street of the network: a straight segment from `start` to `end` (ground plane) whose two
// sides carry facades `width` metres apart.
struct Street {
  std::string name;
  int items = 0;
  double length = 0;
  double width = 0;
  Eigen::Vector2d start = Eigen::Vector2d::Zero(), end = Eigen::Vector2d::Zero();
  std::vector<size_t> neighbours;  // streets sharing a junction with this one, by index

  Eigen::Vector2d direction() const { return (end - start) / length; }
  // The unit normal to the left of `direction()`.
  Eigen::Vector2d left() const { return {-direction().y(), direction().x()}; }
  // "NAME/NN": the product of the section holding `along` metres from `start` (clamped).
  std::string product_at(double along) const;
};

// What a planar rectangle is part of. Facades, the road, the closing walls at the network's
// ends and lamp posts are in every condition; posters belong to the normal state or to the
// "change" state; vans and scaffolding only to the "change" state.
enum class SurfaceKind : uint8_t { facade, road, wall, lamp, poster, van, scaffold };
const char* surface_kind_name(SurfaceKind k);

// A textured planar rectangle: points origin + a * u + b * v for a in [0, width] and
// b in [0, height] metres, with u and v orthonormal. Texture pixel (x, y) of the rectangle
// `rect` of texture `texture` lies at a = (x - rect.x) * width / rect.width, likewise b.
struct Surface {
  SurfaceKind kind = SurfaceKind::facade;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d u = Eigen::Vector3d::UnitX(), v = -Eigen::Vector3d::UnitZ();
  double width = 0, height = 0;  // metres
  int texture = 0;
  cv::Rect rect;   // in the texture's full-resolution image
  int street = -1;  // the street it belongs to, or -1
  int side = 0;     // +1 left, -1 right of the street's direction, 0 neither
  // Which state it belongs to: 0 every condition, 1 only without structural change, 2 only
  // with it (the "change" condition).
  int state = 0;
  // A regular grid of windows, in metres from the rectangle's origin along u and v (facades
  // only; cols == 0 for none). Night lights some of them.
  struct Windows {
    double x0 = 0, y0 = 0, pitch_x = 0, pitch_y = 0, w = 0, h = 0;
    int cols = 0, rows = 0;
  } windows;
  bool emissive = false;  // a lamp head: lit at night

  Eigen::Vector3d normal() const { return u.cross(v); }
};

struct MakeOptions {
  uint64_t seed = 1;
  std::vector<StreetSpec> catalogue = table_one();
  // Where the photographs are: Debian's opencv-doc package.
  std::filesystem::path photo_dir = "/usr/share/doc/opencv-doc/examples/data";
  double pixels_per_metre = 40;  // texture resolution, in [10, 200]
  int jpeg_quality = 90;         // textures are stored as JPEG
};

namespace detail {
struct WorldData;
}

// An immutable street world; copies share their data.
class World {
 public:
  // Lays out the network, cuts the photographs into textures and builds every surface.
  // Code::not_found naming the opencv-doc package when a photograph is missing;
  // Code::invalid for a bad catalogue or option.
  static Result<World> make(const MakeOptions& options);
  // Reads a directory written by save(): world.json and textures/. The photographs are not
  // needed. Code::not_found when there is no world.json, Code::corruption when it or a
  // texture is malformed.
  static Result<World> load(const std::filesystem::path& dir);
  // Writes the world to `dir`, which must not exist: into a temporary sibling, then renamed,
  // so that `dir` appears complete or not at all. Code::conflict when `dir` exists,
  // Code::io on a write failure.
  Status save(const std::filesystem::path& dir) const;

  uint64_t seed() const;
  double pixels_per_metre() const;
  const std::vector<Street>& streets() const;
  std::optional<size_t> find_street(std::string_view name) const;
  // Every surface of every state (see Surface::state).
  const std::vector<Surface>& surfaces() const;
  // The full-resolution grey texture `i` (CV_8UC1).
  const cv::Mat& texture(int i) const;
  size_t texture_count() const;
  // The products next to "STREET/NN": NN-1 and NN+1 on the same street, and the first or
  // last product of each street meeting it at a junction when NN is at that end. Empty for
  // an unknown label.
  std::vector<std::string> adjacent_products(std::string_view label) const;
  // The photographs the textures were cut from (file names), for provenance.
  const std::vector<std::string>& photos() const;

  const detail::WorldData& data() const { return *d_; }

 private:
  explicit World(std::shared_ptr<const detail::WorldData> d) : d_(std::move(d)) {}
  std::shared_ptr<const detail::WorldData> d_;
};

// A condition: how the same world looks at one time and in one weather. Each is a pure
// function of (world seed, condition, foray seed).
struct Condition {
  std::string name;
  std::string description;
  double gain = 1.0;         // exposure: radiance multiplier
  double gamma = 1.0;        // output = input ^ gamma (in [0, 1]); > 1 darkens midtones
  double contrast = 1.0;     // about mid-grey, before gamma
  double temperature = 6500; // kelvin: warm light lifts red surfaces, cool light blue ones
  double sky = 215;          // sky grey level before gain
  double noise = 1.0;        // sensor noise sigma, grey levels
  double fog_distance = 0;   // metres for contrast to fall by 1/e; 0 = no fog
  double fog_level = 0;      // the grey level fog tends to
  double blur = 0;           // Gaussian sigma, pixels (rain)
  int streaks = 0;           // rain streaks per frame
  bool shadows = false;      // hard sun shadows on the road and facades
  double sun_elevation = 0;  // degrees
  bool night = false;        // ambient low, street lights and lit windows
  bool change = false;       // structural change: vans, scaffolding, swapped posters
};

// day, dawn, dusk, overcast, sun, fog, rain, noise, night, change.
const std::vector<Condition>& conditions();
// Code::invalid naming the condition and the known ones.
Result<Condition> find_condition(std::string_view name);

struct ForayOptions {
  std::string street;
  std::string condition = "day";
  uint64_t seed = 1;
  double spacing = 1.0;          // metres between frames, > 0
  size_t frames = 0;             // at most this many frames; 0 = the whole street
  bool reverse = false;          // drive from the street's end to its start
  double lateral_sigma = 0.5;    // metres, smooth (correlation length 15 m)
  double speed_jitter = 0.1;     // spacing varies by this fraction, smoothly
  double heading_sigma = 1.0;    // degrees, smooth, on top of the path's own heading
  double odometry_scale_sigma = 0.015;      // sigma of the foray's distance scale bias
  double odometry_translation_sigma = 0.01; // per-frame noise, fraction of the step
  double odometry_yaw_sigma = 0.2;          // degrees per frame
  double gps_sigma = 3.0;        // metres, correlated frame to frame (0.9)
};

struct ForayFrame {
  std::string name;        // "000000.png"
  Pose world_from_camera;  // ground truth
  Pose odometry;           // noisy pose of this camera in the previous one; identity first
  Eigen::Vector2d gps = Eigen::Vector2d::Zero();
  std::string product;
  double along = 0;        // metres from the street's start (ground truth)
  double lateral = 0;      // metres left of the street's centre line
};

struct Foray {
  ForayOptions options;
  uint64_t world_seed = 0;
  Condition condition;
  size_t street = 0;
  double odometry_scale_bias = 0;  // the realised distance scale error of the odometry
  std::vector<ForayFrame> frames;
};

// Plans a drive along one street: ground-truth poses with smooth lateral, speed and heading
// jitter, noisy odometry, noisy GPS and the product at each frame. Code::invalid for an
// unknown street or condition (naming it) or bad options.
Result<Foray> plan_foray(const World& world, const ForayOptions& options);

// Renders frames of a world. Thread-safe: render() is const and may run on many threads at
// once. The world must outlive the renderer.
class Renderer {
 public:
  explicit Renderer(const World& world, Camera camera = {});

  const Camera& camera() const { return camera_; }

  // Frame `frame` of `foray`: CV_8UC1 grey; with `depth`, CV_32FC1 metres along the optical
  // axis, 0 where there is sky. Asserts frame < foray.frames.size().
  cv::Mat render(const Foray& foray, size_t frame, cv::Mat* depth = nullptr) const;

  // Any pose under any condition; `seed` drives the noise and rain of this frame, and
  // `street` (an index, or -1 for the nearest) the street whose facades cast sun shadows.
  cv::Mat render(const Pose& world_from_camera, const Condition& condition, uint64_t seed,
                 int street = -1, cv::Mat* depth = nullptr) const;

 private:
  struct Impl;
  const World* world_;
  Camera camera_;
  std::shared_ptr<const Impl> impl_;  // per-street shadow casters, lamps
};

struct WriteForayOptions {
  bool depth = true;
  Camera camera;
  // Called after each frame with (frames written, total); may be empty.
  std::function<void(size_t, size_t)> progress;
};

// Writes a foray as the localiser reads it: frames/NNNNNN.png (8-bit grey), depth/NNNNNN.png
// (16-bit millimetres along the optical axis, 0 = none; unless !depth), calib.yml,
// odometry.txt, truth.txt, gps.txt, labels.txt and foray.json. Written into a temporary
// sibling and renamed: `out` appears complete or not at all. Code::conflict when `out`
// exists, Code::invalid when its parent is not a directory, Code::io on a write failure.
Status write_foray(const World& world, const Foray& foray, const std::filesystem::path& out,
                   const WriteForayOptions& options = {});

}  // namespace xmap::world
