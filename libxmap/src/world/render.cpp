// Rendering by homography: each planar surface maps to the image through
// H = K [R a | R b | R o + t], so cv::warpPerspective samples it exactly, and its depth along
// the optical axis is closed-form (1/z is affine in the pixel). A depth buffer resolves
// visibility per pixel; the condition is applied afterwards, from the radiance and depth.
#include <algorithm>
#include <cassert>
#include <cmath>
#include <array>
#include <limits>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "internal.h"

namespace xmap::world {

using detail::WorldData;

namespace {

constexpr double kNear = 0.1;   // metres
constexpr double kFar = 160.0;  // beyond this the street is left to the sky (and the fog)

struct Block {
  double a0, a1, h;
};

}  // namespace

struct Renderer::Impl {
  // Per street, per side (0 left, 1 right): its buildings by position along the street.
  std::vector<std::array<std::vector<Block>, 2>> blocks;
  std::vector<Eigen::Vector3d> lamps;  // lamp heads, world
};

Renderer::Renderer(const World& world, Camera camera) : world_(&world), camera_(camera) {
  auto impl = std::make_shared<Impl>();
  const WorldData& d = world.data();
  impl->blocks.resize(d.streets.size());
  for (const Surface& s : d.surfaces) {
    if (s.kind == SurfaceKind::facade && s.street >= 0) {
      const Street& st = d.streets[size_t(s.street)];
      Eigen::Vector2d o2(s.origin.x(), s.origin.y());
      double a = (o2 - st.start).dot(st.direction());
      double a0 = s.side > 0 ? a : a - s.width;
      impl->blocks[size_t(s.street)][s.side > 0 ? 0 : 1].push_back({a0, a0 + s.width, s.height});
    }
    if (s.emissive) impl->lamps.push_back(s.origin + s.u * (s.width / 2) + s.v * (s.height / 2));
  }
  for (auto& sides : impl->blocks)
    for (auto& v : sides) std::sort(v.begin(), v.end(), [](const Block& x, const Block& y) { return x.a0 < y.a0; });
  impl_ = impl;
}

cv::Mat Renderer::render(const Foray& foray, size_t frame, cv::Mat* depth) const {
  assert(frame < foray.frames.size());
  uint64_t seed = detail::mix(detail::mix(foray.world_seed, detail::hash_string(foray.condition.name)),
                              detail::mix(foray.options.seed, frame));
  return render(foray.frames[frame].world_from_camera, foray.condition, seed, int(foray.street), depth);
}

namespace {

// Approximately normal, mean 0 and variance 1, from one 64-bit hash: the sum of four 16-bit
// uniforms (Irwin-Hall), integer arithmetic only.
inline float pixel_normal(uint64_t h) {
  uint32_t s = uint32_t(h & 0xffff) + uint32_t((h >> 16) & 0xffff) + uint32_t((h >> 32) & 0xffff) +
               uint32_t(h >> 48);
  // Sum of four U(0,1) has mean 2 and variance 1/3.
  return (float(s) * (1.0f / 65536.0f) - 2.0f) * 1.7320508f;
}

Eigen::Vector3d sun_direction(uint64_t world_seed, const Condition& c) {
  detail::Rng r(detail::mix(world_seed, detail::hash_string(c.name) ^ 0x73756eULL));
  double az = r.uniform(0, 2 * M_PI), el = c.sun_elevation * M_PI / 180;
  return {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
}

}  // namespace

cv::Mat Renderer::render(const Pose& pose, const Condition& cond, uint64_t seed, int street_hint,
                         cv::Mat* depth_out) const {
  const WorldData& d = world_->data();
  const Camera& cam = camera_;
  const int W = cam.width, H = cam.height;
  const Eigen::Matrix3d Rwc = pose.rotation.normalized().toRotationMatrix();
  const Eigen::Vector3d twc = pose.translation;
  const Eigen::Matrix3d Rcw = Rwc.transpose();
  const Eigen::Vector3d tcw = -Rcw * twc;
  Eigen::Matrix3d K;
  K << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1;

  const float inf = std::numeric_limits<float>::infinity();
  cv::Mat rad(H, W, CV_32F, cv::Scalar(0)), zbuf(H, W, CV_32F, cv::Scalar(inf));
  cv::Mat emit;
  if (cond.night) emit = cv::Mat(H, W, CV_32F, cv::Scalar(0));
  const Eigen::Vector3d sun = sun_direction(d.seed, cond);
  const double warmth = (6500.0 - cond.temperature) / 6500.0;
  const uint64_t night_key = detail::mix(d.seed, detail::hash_string(cond.name));

  cv::Mat patch, mpatch;
  for (size_t si = 0; si < d.surfaces.size(); ++si) {
    const Surface& s = d.surfaces[si];
    if ((s.state == 1 && cond.change) || (s.state == 2 && !cond.change)) continue;
    Eigen::Vector3d centre = s.origin + s.u * (s.width / 2) + s.v * (s.height / 2);
    if ((centre - twc).norm() - 0.5 * std::hypot(s.width, s.height) > kFar) continue;
    // Corners in the camera frame, clipped to z >= near (Sutherland-Hodgman, one plane).
    Eigen::Vector3d c[4] = {s.origin, s.origin + s.u * s.width, s.origin + s.u * s.width + s.v * s.height,
                            s.origin + s.v * s.height};
    for (auto& p : c) p = Rcw * p + tcw;
    Eigen::Vector3d poly[8];
    int np = 0;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d &a = c[k], &b = c[(k + 1) % 4];
      bool ia = a.z() >= kNear, ib = b.z() >= kNear;
      if (ia) poly[np++] = a;
      if (ia != ib) poly[np++] = a + (b - a) * ((kNear - a.z()) / (b.z() - a.z()));
    }
    if (np < 3) continue;
    double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18, xc = 0, yc = 0;
    for (int k = 0; k < np; ++k) {
      double x = cam.fx * poly[k].x() / poly[k].z() + cam.cx, y = cam.fy * poly[k].y() / poly[k].z() + cam.cy;
      x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
      xc += x / np, yc += y / np;
    }
    int bx0 = std::max(0, int(std::floor(x0)) - 1), by0 = std::max(0, int(std::floor(y0)) - 1);
    int bx1 = std::min(W - 1, int(std::ceil(x1)) + 1), by1 = std::min(H - 1, int(std::ceil(y1)) + 1);
    if (bx0 > bx1 || by0 > by1) continue;
    cv::Rect roi(bx0, by0, bx1 - bx0 + 1, by1 - by0 + 1);

    // Texture pixel (rect-relative, full resolution) to image pixel, and back.
    Eigen::Matrix3d A;
    A.col(0) = Rcw * s.u * (s.width / s.rect.width);
    A.col(1) = Rcw * s.v * (s.height / s.rect.height);
    A.col(2) = Rcw * s.origin + tcw;
    Eigen::Matrix3d Hm = K * A;
    if (std::abs(Hm.determinant()) < 1e-12) continue;  // seen edge-on
    Eigen::Matrix3d Minv = Hm.inverse();
    // The pyramid level whose texels are about one pixel at the polygon's centre.
    xc = std::clamp(xc, 0.0, double(W - 1)), yc = std::clamp(yc, 0.0, double(H - 1));
    Eigen::Vector3d q = Minv * Eigen::Vector3d(xc, yc, 1);
    double jw = q.z();
    double j00 = (Minv(0, 0) - q.x() / jw * Minv(2, 0)) / jw, j01 = (Minv(0, 1) - q.x() / jw * Minv(2, 1)) / jw;
    double j10 = (Minv(1, 0) - q.y() / jw * Minv(2, 0)) / jw, j11 = (Minv(1, 1) - q.y() / jw * Minv(2, 1)) / jw;
    double texels = std::sqrt(std::abs(j00 * j11 - j01 * j10));
    const detail::Texture& tex = d.textures[size_t(s.texture)];
    int level = 0;
    while (level + 1 < int(tex.levels.size()) && texels >= double(2 << level)) ++level;
    const double scale = 1.0 / double(1 << level);
    Eigen::Matrix3d T_roi, T_rect, D;
    T_roi << 1, 0, bx0, 0, 1, by0, 0, 0, 1;
    T_rect << 1, 0, s.rect.x, 0, 1, s.rect.y, 0, 0, 1;
    D << scale, 0, 0, 0, scale, 0, 0, 0, 1;
    Eigen::Matrix3d Mw = D * T_rect * Minv * T_roi;
    cv::Matx33d mw;
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) mw(r, k) = Mw(r, k);
    cv::warpPerspective(tex.levels[size_t(level)], patch, mw, roi.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                        cv::BORDER_REPLICATE);
    if (!tex.mask.empty()) {
      Eigen::Matrix3d Mm = T_rect * Minv * T_roi;
      cv::Matx33d mm;
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < 3; ++k) mm(r, k) = Mm(r, k);
      cv::warpPerspective(tex.mask, mpatch, mm, roi.size(), cv::INTER_NEAREST | cv::WARP_INVERSE_MAP,
                          cv::BORDER_CONSTANT, cv::Scalar(0));
    }
    // 1/z = (n . ray) / (n . p0), affine in the pixel.
    Eigen::Vector3d n = Rcw * s.normal(), p0 = A.col(2);
    double dist = n.dot(p0);
    if (std::abs(dist) < 1e-9) continue;
    const double iz_x = n.x() / cam.fx / dist, iz_y = n.y() / cam.fy / dist,
                 iz_0 = (n.z() - n.x() * cam.cx / cam.fx - n.y() * cam.cy / cam.fy) / dist;
    // Shading: colour temperature by the surface's colour balance; sun by its facing.
    double gain = 1.0 + 1.5 * warmth * tex.chroma;
    if (cond.shadows) {
      Eigen::Vector3d nw = s.normal();
      if (nw.dot(twc - s.origin) < 0) nw = -nw;
      gain *= 0.75 + 0.45 * std::max(0.0, nw.dot(sun));
    }
    const double m00 = Minv(0, 0), m01 = Minv(0, 1), m02 = Minv(0, 2), m10 = Minv(1, 0), m11 = Minv(1, 1),
                 m12 = Minv(1, 2), m20 = Minv(2, 0), m21 = Minv(2, 1), m22 = Minv(2, 2);
    const double rw = s.rect.width, rh = s.rect.height;
    const bool night_lit = cond.night && s.windows.cols > 0;
    const double mx = s.width / rw, my = s.height / rh;
    const float emission = s.emissive && cond.night ? 255.0f : 0.0f;
    for (int yr = 0; yr < roi.height; ++yr) {
      const int y = by0 + yr;
      float* zrow = zbuf.ptr<float>(y);
      float* rrow = rad.ptr<float>(y);
      float* erow = cond.night ? emit.ptr<float>(y) : nullptr;
      const uint8_t* prow = patch.ptr<uint8_t>(yr);
      const uint8_t* mrow = tex.mask.empty() ? nullptr : mpatch.ptr<uint8_t>(yr);
      for (int xr = 0; xr < roi.width; ++xr) {
        const int x = bx0 + xr;
        const double iz = iz_x * x + iz_y * y + iz_0;
        if (iz <= 1.0 / kFar) continue;  // behind the camera, or too far
        const double z = 1.0 / iz;
        if (z < kNear || z >= zrow[x]) continue;
        const double w = m20 * x + m21 * y + m22;
        const double tu = (m00 * x + m01 * y + m02) / w, tv = (m10 * x + m11 * y + m12) / w;
        if (!(tu >= 0 && tu < rw && tv >= 0 && tv < rh)) continue;
        if (mrow && mrow[xr] < 128) continue;
        zrow[x] = float(z);
        rrow[x] = float(prow[xr] * gain);
        if (erow) {
          float e = emission;
          if (night_lit) {
            // Some windows are lit, the same ones on every night foray.
            double fx = (tu * mx - s.windows.x0) / s.windows.pitch_x, fy = (tv * my - s.windows.y0) / s.windows.pitch_y;
            int col = int(std::floor(fx)), row = int(std::floor(fy));
            if (col >= 0 && col < s.windows.cols && row >= 0 && row < s.windows.rows &&
                (fx - col) * s.windows.pitch_x < s.windows.w && (fy - row) * s.windows.pitch_y < s.windows.h &&
                detail::mix(night_key, (uint64_t(si) << 20) ^ (uint64_t(row) << 10) ^ uint64_t(col)) % 100 < 35)
              e = 120.0f + 0.5f * prow[xr];
          }
          erow[x] = e;
        }
      }
    }
  }

  // The street whose facades cast the sun's shadows: the given one, or the nearest.
  size_t street = 0;
  if (street_hint >= 0 && size_t(street_hint) < d.streets.size()) {
    street = size_t(street_hint);
  } else {
    double best = 1e18;
    for (size_t i = 0; i < d.streets.size(); ++i) {
      const Street& st = d.streets[i];
      Eigen::Vector2d p(twc.x(), twc.y());
      double a = std::clamp((p - st.start).dot(st.direction()), 0.0, st.length);
      double dd = (st.start + a * st.direction() - p).norm();
      if (dd < best) best = dd, street = i;
    }
  }
  const Street& st = d.streets[street];
  const Eigen::Vector3d sd(st.direction().x(), st.direction().y(), 0), sl(st.left().x(), st.left().y(), 0);
  const Eigen::Vector3d so(st.start.x(), st.start.y(), 0);
  std::vector<Eigen::Vector3d> lamps;
  if (cond.night)
    for (const auto& l : impl_->lamps)
      if ((l - twc).norm() < kFar) lamps.push_back(l);
  const double s_a = sun.dot(sd), s_l = sun.dot(sl), s_z = sun.z();
  auto in_shadow = [&](const Eigen::Vector3d& p) {
    Eigen::Vector3d q = p - so;
    double a = q.dot(sd), l = q.dot(sl);
    if (a < -st.width || a > st.length + st.width) return false;
    for (int side : {+1, -1}) {
      double ls = side * st.width / 2;
      if (s_l * side <= 1e-6 || side * l > st.width / 2 - 0.05) continue;
      double lambda = (ls - l) / s_l;
      double qa = a + lambda * s_a, qz = p.z() + lambda * s_z;
      const auto& bl = impl_->blocks[street][side > 0 ? 0 : 1];
      auto it = std::upper_bound(bl.begin(), bl.end(), qa, [](double v, const Block& b) { return v < b.a0; });
      if (it == bl.begin()) continue;
      --it;
      if (qa <= it->a1 && qz < it->h) return true;
    }
    return false;
  };

  // Radiance to grey: shadows, street lights, fog, then exposure, contrast and gamma.
  const bool need_point = cond.shadows || cond.night;
  const double fog_k = cond.fog_distance > 0 ? 1.0 / cond.fog_distance : 0;
  float lut[4097];
  for (int i = 0; i <= 4096; ++i) lut[i] = float(255.0 * std::pow(i / 4096.0, cond.gamma));
  for (int y = 0; y < H; ++y) {
    float* zrow = zbuf.ptr<float>(y);
    float* rrow = rad.ptr<float>(y);
    const float* erow = cond.night ? emit.ptr<float>(y) : nullptr;
    for (int x = 0; x < W; ++x) {
      double v;
      const double z = zrow[x];
      if (z == double(inf)) {
        v = cond.fog_distance > 0 ? cond.fog_level : cond.sky * (0.93 + 0.07 * y / H);
        zrow[x] = 0;
      } else {
        v = rrow[x];
        if (need_point) {
          Eigen::Vector3d pc((x - cam.cx) / cam.fx * z, (y - cam.cy) / cam.fy * z, z);
          Eigen::Vector3d pw = Rwc * pc + twc;
          if (cond.shadows && in_shadow(pw)) v *= 0.45;
          if (cond.night) {
            double illum = 0.05;
            for (const auto& l : lamps) illum += 1.2 / (1.0 + (l - pw).squaredNorm() / 30.0);
            v = v * illum + erow[x];
          }
        }
        if (fog_k > 0) {
          double t = std::exp(-z * fog_k);
          v = v * t + cond.fog_level * (1 - t);
        }
      }
      v = (v * cond.gain / 255.0 - 0.5) * cond.contrast + 0.5;
      v = std::clamp(v, 0.0, 1.0);
      rrow[x] = lut[int(v * 4096.0 + 0.5)];
    }
  }
  if (cond.blur > 0) cv::GaussianBlur(rad, rad, {0, 0}, cond.blur, cond.blur, cv::BORDER_REFLECT);
  detail::Rng r(seed);
  for (int k = 0; k < cond.streaks; ++k) {
    // Rain: short bright streaks, slanted by a common wind.
    int x = r.below(W), y = r.below(H), len = 8 + r.below(24);
    double slant = 0.15 + 0.05 * r.uniform();
    cv::line(rad, {x, y}, {x + int(len * slant), y + len}, cv::Scalar(cond.gain * (150 + 40 * r.uniform())), 1, cv::LINE_8);
  }
  cv::Mat out(H, W, CV_8U);
  const uint64_t noise_key = detail::mix(seed, 0x6e6f697365ULL);
  for (int y = 0; y < H; ++y) {
    const float* rrow = rad.ptr<float>(y);
    uint8_t* orow = out.ptr<uint8_t>(y);
    for (int x = 0; x < W; ++x) {
      float v = rrow[x];
      if (cond.noise > 0) v += float(cond.noise) * pixel_normal(detail::splitmix64(noise_key + uint64_t(y) * 65536u + uint64_t(x)));
      orow[x] = uint8_t(std::clamp(int(std::floor(v + 0.5f)), 0, 255));
    }
  }
  if (depth_out) *depth_out = zbuf;
  return out;
}

}  // namespace xmap::world
