// The street network, its surfaces and textures: made from photographs, saved, loaded.
#include "xmap/world/world.h"

#include <unistd.h>

#include <algorithm>
#include <cassert>
#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "internal.h"

namespace xmap::world {

using detail::Rng;
using detail::Texture;
using detail::WorldData;
namespace fs = std::filesystem;

std::vector<StreetSpec> table_one() {
  return {{"ST-ANNES", 12, 143},   {"BEVINGTON", 15, 180}, {"RHODES", 21, 260},
          {"TRINITY", 28, 350},    {"BLACKHALL", 17, 210}, {"OBSERVATORY", 26, 322},
          {"ORI", 36, 450},        {"BROAD", 18, 440},     {"MATERIALS", 24, 300}};
}

Result<std::vector<StreetSpec>> parse_catalogue(std::string_view text, std::string_view source) {
  std::vector<StreetSpec> out;
  std::set<std::string> names;
  size_t lineno = 0, pos = 0;
  while (pos <= text.size()) {
    size_t nl = text.find('\n', pos);
    std::string_view line = text.substr(pos, nl == std::string_view::npos ? text.npos : nl - pos);
    pos = nl == std::string_view::npos ? text.size() + 1 : nl + 1;
    ++lineno;
    std::istringstream in{std::string(line)};
    std::string name, items_s, length_s, extra;
    if (!(in >> name) || name[0] == '#') continue;
    auto bad = [&](std::string_view why) {
      return Error(Code::invalid, "{}:{}: {}", source, lineno, why);
    };
    if (!(in >> items_s >> length_s) || (in >> extra)) return bad("expected 'NAME ITEMS LENGTH'");
    if (name.find('/') != std::string::npos) return bad(fmt::format("street name '{}' contains '/'", name));
    int items = 0;
    auto [p1, e1] = std::from_chars(items_s.data(), items_s.data() + items_s.size(), items);
    if (e1 != std::errc() || p1 != items_s.data() + items_s.size() || items < 1 || items > 999)
      return bad(fmt::format("bad item count '{}' (want 1 to 999)", items_s));
    double length = 0;
    auto [p2, e2] = std::from_chars(length_s.data(), length_s.data() + length_s.size(), length);
    if (e2 != std::errc() || p2 != length_s.data() + length_s.size() || !(length >= 20 && length <= 5000))
      return bad(fmt::format("bad length '{}' (want 20 to 5000 metres)", length_s));
    if (!names.insert(name).second) return bad(fmt::format("duplicate street '{}'", name));
    out.push_back({name, items, length});
  }
  if (out.empty()) return Error(Code::invalid, "{}: no street in catalogue", source);
  return out;
}

std::string Street::product_at(double along) const {
  int i = int(std::floor(along / (length / items)));
  i = std::clamp(i, 0, items - 1);
  return fmt::format("{}/{:02d}", name, i);
}

const char* surface_kind_name(SurfaceKind k) {
  switch (k) {
    case SurfaceKind::facade: return "facade";
    case SurfaceKind::road: return "road";
    case SurfaceKind::wall: return "wall";
    case SurfaceKind::lamp: return "lamp";
    case SurfaceKind::poster: return "poster";
    case SurfaceKind::van: return "van";
    case SurfaceKind::scaffold: return "scaffold";
  }
  return "?";
}

namespace {

std::optional<SurfaceKind> parse_kind(std::string_view s) {
  for (int k = 0; k <= int(SurfaceKind::scaffold); ++k)
    if (s == surface_kind_name(SurfaceKind(k))) return SurfaceKind(k);
  return std::nullopt;
}

// Photographs of Debian's opencv-doc examples, by role. Left out on purpose: images tests
// evaluate on (leuven, graf, box, aloe, left/right stereo pairs), calibration patterns,
// synthetic drawings, text and logos; ViSP images train the vocabulary and are not used.
const char* const kPhotos[] = {
    "building.jpg", "home.jpg",     "aero1.jpg",     "aero3.jpg",       "board.jpg",
    "baboon.jpg",   "fruits.jpg",   "apple.jpg",     "orange.jpg",      "butterfly.jpg",
    "squirrel_cls.jpg", "messi5.jpg", "stuff.jpg",   "basketball1.png", "rubberwhale1.png",
    "chicky_512.png", "ela_original.jpg", "licenseplate_motion.jpg", "starry_night.jpg",
    "smarties.png", "pca_test1.jpg"};

struct Photo {
  std::string name;
  cv::Mat grey;
  cv::Mat chroma;  // CV_32F, (R - B) / 255
};

class Maker {
 public:
  Maker(const MakeOptions& o, std::vector<Photo> photos) : o_(o), photos_(std::move(photos)) {}

  Result<WorldData> run();

 private:
  int px(double metres) const { return std::max(1, int(std::lround(metres * o_.pixels_per_metre))); }

  // A random crop of photo `p` with width/height near `aspect`, covering `frac` of its size.
  cv::Rect crop_rect(Rng& r, const Photo& p, double aspect, double fmin, double fmax) const {
    double f = r.uniform(fmin, fmax);
    int w = std::max(8, int(p.grey.cols * f));
    int h = std::max(8, int(w / aspect));
    if (h > p.grey.rows) {
      h = p.grey.rows;
      w = std::min(p.grey.cols, std::max(8, int(h * aspect)));
    }
    int x = r.below(p.grey.cols - w + 1), y = r.below(p.grey.rows - h + 1);
    return {x, y, w, h};
  }
  // A crop resized to (w, h) pixels with contrast `c` about a mean of `mean`; its chroma in *chroma.
  cv::Mat patch(Rng& r, int photo, int w, int h, double c, double mean, double* chroma,
                double fmin = 0.3, double fmax = 0.7) const {
    const Photo& p = photos_[size_t(photo)];
    cv::Rect rc = crop_rect(r, p, double(w) / h, fmin, fmax);
    cv::Mat out;
    cv::resize(p.grey(rc), out, {w, h}, 0, 0, cv::INTER_AREA);
    double m = cv::mean(out)[0];
    out.convertTo(out, CV_8U, c, mean - c * m);
    if (chroma) *chroma = cv::mean(p.chroma(rc))[0];
    return out;
  }
  int add_texture(cv::Mat grey, double chroma, cv::Mat mask = {});
  cv::Mat facade_texture(Rng& r, double len, double h, Surface::Windows* win, double* chroma);
  void street_surfaces(size_t i);

  const MakeOptions& o_;
  std::vector<Photo> photos_;
  WorldData d_;
  std::vector<cv::Mat> window_pool_;
  std::vector<int> poster_pool_;  // texture ids
  int lamp_post_tex_ = 0, lamp_head_tex_ = 0;
};

int Maker::add_texture(cv::Mat grey, double chroma, cv::Mat mask) {
  Texture t;
  int id = int(d_.textures.size());
  t.file = fmt::format("textures/{:04d}.jpg", id);
  std::vector<uchar> buf;
  cv::imencode(".jpg", grey, buf, {cv::IMWRITE_JPEG_QUALITY, o_.jpeg_quality});
  t.encoded.assign(buf.begin(), buf.end());
  if (!mask.empty()) {
    t.mask_file = fmt::format("textures/{:04d}-mask.png", id);
    cv::imencode(".png", mask, buf, {cv::IMWRITE_PNG_COMPRESSION, 9});
    t.mask_encoded.assign(buf.begin(), buf.end());
  }
  t.chroma = chroma;
  bool ok = detail::decode_texture(t);
  assert(ok);
  (void)ok;
  d_.textures.push_back(std::move(t));
  return id;
}

// A building front: a wall tiled from one photograph and mixed with another, a ground floor
// of shop windows cut from a third, and a grid of identical windows cut from a crop shared by
// many buildings (the perceptual aliasing of real streets).
cv::Mat Maker::facade_texture(Rng& r, double len, double h, Surface::Windows* win, double* chroma) {
  int W = px(len), H = px(h);
  int np = int(photos_.size());
  double wall_mean = r.uniform(90, 190);
  double ca = 0, cb = 0, cs = 0;
  int tw = px(r.uniform(2.5, 6)), th = px(r.uniform(2.5, 6));
  cv::Mat tile = patch(r, r.below(np), tw, th, r.uniform(0.35, 0.7), wall_mean, &ca);
  cv::Mat wall;
  cv::repeat(tile, H / th + 1, W / tw + 1, wall);
  wall = wall(cv::Rect(0, 0, W, H)).clone();
  double mixw = 0;
  if (r.chance(0.6)) {
    mixw = r.uniform(0.2, 0.45);
    int tw2 = px(r.uniform(1.5, 8)), th2 = px(r.uniform(1.5, 8));
    cv::Mat t2 = patch(r, r.below(np), tw2, th2, 0.5, wall_mean, &cb), w2;
    cv::repeat(t2, H / th2 + 1, W / tw2 + 1, w2);
    cv::addWeighted(wall, 1 - mixw, w2(cv::Rect(0, 0, W, H)), mixw, 0, wall);
  }
  // Ground floor: shop windows between pillars, a fascia above.
  double shop_h = 3.6;
  int ground = H - px(shop_h);
  int panels = std::max(1, int(std::lround(len / 5.0)));
  double pw = len / panels;
  double fascia = r.uniform(30, 70) + (r.chance(0.3) ? 150 : 0);
  cv::rectangle(wall, cv::Rect(0, ground, W, px(0.4)), cv::Scalar(fascia), cv::FILLED);
  int shop_photo = r.below(np);
  for (int k = 0; k < panels; ++k) {
    int x0 = px(k * pw + 0.35), x1 = px((k + 1) * pw - 0.35);
    int y0 = ground + px(0.55), y1 = H - px(0.35);
    if (x1 - x0 < 4 || y1 - y0 < 4) continue;
    cv::Mat shop = patch(r, shop_photo, x1 - x0, y1 - y0, r.uniform(0.7, 1.0), r.uniform(70, 130), &cs);
    shop.copyTo(wall(cv::Rect(x0, y0, x1 - x0, y1 - y0)));
    cv::rectangle(wall, cv::Rect(x0, y0, x1 - x0, y1 - y0), cv::Scalar(35), std::max(1, px(0.06)));
  }
  // Upper floors: one window crop repeated in a grid.
  *win = {};
  double pitch_y = r.uniform(3.0, 3.4), pitch_x = r.uniform(2.2, 3.5);
  double ww = r.uniform(1.0, std::min(1.6, pitch_x - 0.6)), wh = r.uniform(1.4, 2.0);
  int rows = int((h - shop_h - 1.0) / pitch_y);
  int cols = int((len - 1.2 - ww) / pitch_x) + 1;
  if (rows >= 1 && cols >= 1 && len >= 3) {
    const cv::Mat& src = window_pool_[size_t(r.below(int(window_pool_.size())))];
    cv::Mat wimg;
    cv::resize(src, wimg, {px(ww), px(wh)}, 0, 0, cv::INTER_AREA);
    double glass = r.uniform(50, 110);
    double m = cv::mean(wimg)[0];
    wimg.convertTo(wimg, CV_8U, 0.8, glass - 0.8 * m);
    int frame = std::max(1, px(0.08));
    cv::rectangle(wimg, cv::Rect(0, 0, wimg.cols, wimg.rows), cv::Scalar(r.uniform(30, 60)), frame);
    cv::line(wimg, {wimg.cols / 2, 0}, {wimg.cols / 2, wimg.rows}, cv::Scalar(40), std::max(1, frame / 2));
    double span = (cols - 1) * pitch_x + ww;
    win->x0 = (len - span) / 2;
    win->y0 = h - shop_h - rows * pitch_y + (pitch_y - wh) / 2;
    win->pitch_x = pitch_x;
    win->pitch_y = pitch_y;
    win->w = ww;
    win->h = wh;
    win->cols = cols;
    win->rows = rows;
    double sill = std::min(255.0, wall_mean + 45);
    for (int row = 0; row < rows; ++row)
      for (int col = 0; col < cols; ++col) {
        int x = px(win->x0 + col * pitch_x), y = px(win->y0 + row * pitch_y);
        cv::Rect dst(x, y, wimg.cols, wimg.rows);
        dst &= cv::Rect(0, 0, W, H);
        if (dst.area() == 0) continue;
        wimg(cv::Rect(0, 0, dst.width, dst.height)).copyTo(wall(dst));
        cv::rectangle(wall, cv::Rect(x - frame, y + wimg.rows, wimg.cols + 2 * frame, px(0.12)) & cv::Rect(0, 0, W, H),
                      cv::Scalar(sill), cv::FILLED);
      }
  }
  // Cornice, and the party walls at both ends.
  cv::rectangle(wall, cv::Rect(0, 0, W, px(0.35)), cv::Scalar(std::min(255.0, wall_mean + 40)), cv::FILLED);
  cv::rectangle(wall, cv::Rect(0, px(0.35), W, std::max(1, px(0.08))), cv::Scalar(40), cv::FILLED);
  cv::rectangle(wall, cv::Rect(0, 0, std::max(1, px(0.12)), H), cv::Scalar(45), cv::FILLED);
  cv::rectangle(wall, cv::Rect(W - std::max(1, px(0.12)), 0, std::max(1, px(0.12)), H), cv::Scalar(45), cv::FILLED);
  *chroma = (1 - mixw) * 0.8 * ca + mixw * 0.8 * cb + 0.2 * cs;
  return wall;
}

// Facades extend to meet their neighbours at the corners of each junction: on the inside of
// a turn they stop short of the crossing street, on the outside they run across its end.
void Maker::street_surfaces(size_t i) {
  const Street& s = d_.streets[i];
  const size_t n = d_.streets.size();
  Rng r(detail::mix(d_.seed, detail::hash_string(s.name)));
  Eigen::Vector3d d(s.direction().x(), s.direction().y(), 0), nl(s.left().x(), s.left().y(), 0);
  Eigen::Vector3d o(s.start.x(), s.start.y(), 0), up = Eigen::Vector3d::UnitZ();
  auto at = [&](double along, double lateral, double z) -> Eigen::Vector3d {
    return o + along * d + lateral * nl + z * up;
  };
  double hw = s.width / 2;
  // Even streets run along +x and odd ones along +y: the turn into the next is left from an
  // even street and right from an odd one.
  auto turn_after = [&](size_t k) { return k % 2 == 0 ? +1 : -1; };
  double road0 = i == 0 ? -2.0 : -d_.streets[i - 1].width / 2;
  double road1 = i + 1 == n ? s.length + 2.0 : s.length + d_.streets[i + 1].width / 2;

  for (int side : {+1, -1}) {
    double a0 = i == 0 ? -2.0 : (turn_after(i - 1) == side ? 1 : -1) * d_.streets[i - 1].width / 2;
    double a1 = i + 1 == n ? s.length + 2.0
                           : s.length - (turn_after(i) == side ? 1 : -1) * d_.streets[i + 1].width / 2;
    // Buildings 6 to 25 m long; a short remainder joins the last one.
    std::vector<std::pair<double, double>> blocks;
    for (double a = a0; a < a1 - 1e-9;) {
      double len = r.uniform(6, 25);
      if (a1 - (a + len) < 6) len = a1 - a;
      blocks.push_back({a, a + len});
      a += len;
    }
    Eigen::Vector3d u = side > 0 ? d : Eigen::Vector3d(-d);
    Eigen::Vector3d front = -side * nl;  // from the facade towards the street
    for (auto [b0, b1] : blocks) {
      double len = b1 - b0, h = r.uniform(8, 14);
      Surface f;
      f.kind = SurfaceKind::facade;
      f.origin = at(side > 0 ? b0 : b1, side * hw, h);
      f.u = u;
      f.v = -up;
      f.width = len;
      f.height = h;
      f.street = int(i);
      f.side = side;
      double chroma = 0;
      cv::Mat tex = facade_texture(r, len, h, &f.windows, &chroma);
      f.rect = {0, 0, tex.cols, tex.rows};
      f.texture = add_texture(tex, chroma);
      d_.surfaces.push_back(f);
      // A poster by the pavement; the "change" state swaps most of them for others.
      if (len > 4 && r.chance(0.45)) {
        Surface p = f;
        p.kind = SurfaceKind::poster;
        p.windows = {};
        double pa = r.uniform(0.6, len - 1.8);
        p.origin = f.origin + pa * u + (2.3 - h) * up + front * 0.03;
        p.width = 1.2;
        p.height = 1.7;
        int pi = r.below(int(poster_pool_.size()));
        p.texture = poster_pool_[size_t(pi)];
        p.rect = {0, 0, d_.textures[size_t(p.texture)].levels[0].cols,
                  d_.textures[size_t(p.texture)].levels[0].rows};
        if (r.chance(0.7)) {
          p.state = 1;
          d_.surfaces.push_back(p);
          p.state = 2;
          p.texture = poster_pool_[size_t((pi + 1 + r.below(int(poster_pool_.size()) - 1)) %
                                          int(poster_pool_.size()))];
        }
        d_.surfaces.push_back(p);
      }
      // Scaffolding in front of some buildings, only in the "change" state.
      if (len > 5 && r.chance(0.12)) {
        Surface c;
        c.kind = SurfaceKind::scaffold;
        c.state = 2;
        c.street = int(i);
        c.side = side;
        c.u = u;
        c.v = -up;
        c.width = len - 0.6;
        c.height = h - 0.5;
        c.origin = f.origin + 0.3 * u - 0.5 * up + front * 0.8;
        int W = px(c.width), H = px(c.height);
        double ch = 0;
        cv::Mat metal = patch(r, r.below(int(photos_.size())), W, H, 0.3, 160, &ch);
        cv::Mat mask(H, W, CV_8U, cv::Scalar(0));
        int pole = std::max(2, px(0.07));
        for (double x = 0; x <= c.width + 1e-9; x += 2.0)
          cv::rectangle(mask, cv::Rect(std::min(W - pole, px(x)), 0, pole, H), cv::Scalar(255), cv::FILLED);
        for (double y = 0.3; y < c.height; y += 2.0) {
          cv::rectangle(mask, cv::Rect(0, px(y), W, std::max(2, px(0.25))), cv::Scalar(255), cv::FILLED);
          cv::rectangle(metal, cv::Rect(0, px(y), W, std::max(2, px(0.25))), cv::Scalar(115), cv::FILLED);
        }
        for (double x = 0; x + 2 <= c.width; x += 4.0)
          cv::line(mask, {px(x), H - 1}, {px(x + 2), std::max(0, H - 1 - px(2))}, cv::Scalar(255), pole);
        c.rect = {0, 0, W, H};
        c.texture = add_texture(metal, ch, mask);
        d_.surfaces.push_back(c);
      }
    }
    // Parked vans along the kerb, only in the "change" state.
    for (double a = 4; a + 6 < s.length; a += r.uniform(25, 45)) {
      if (!r.chance(0.5)) continue;
      double vl = 5.5, z0 = 0.25, z1 = 2.6, l_in = hw - 2.4, l_out = hw - 0.4;
      int W = px(vl), H = px(z1 - z0);
      double ch = 0;
      cv::Mat body = patch(r, r.below(int(photos_.size())), W, H, 0.2, r.uniform(170, 225), &ch);
      cv::Mat logo = patch(r, r.below(int(photos_.size())), px(2.2), px(0.9), 1.0, 110, nullptr);
      logo.copyTo(body(cv::Rect(px(1.6), px(0.5), logo.cols, logo.rows)));
      int cab = side > 0 ? W - px(1.4) : 0;
      cv::rectangle(body, cv::Rect(cab, px(0.15), px(1.4), px(0.9)), cv::Scalar(45), cv::FILLED);
      for (double wx : {0.9, 4.6}) {
        double x = side > 0 ? wx : vl - wx;
        cv::circle(body, {px(x), H}, px(0.42), cv::Scalar(25), cv::FILLED);
        cv::circle(body, {px(x), H}, px(0.18), cv::Scalar(120), cv::FILLED);
      }
      Surface v;
      v.kind = SurfaceKind::van;
      v.state = 2;
      v.street = int(i);
      v.side = side;
      v.u = u;
      v.v = -up;
      v.width = vl;
      v.height = z1 - z0;
      v.origin = at(side > 0 ? a : a + vl, side * l_in, z1);
      v.rect = {0, 0, W, H};
      v.texture = add_texture(body, ch);
      d_.surfaces.push_back(v);
      int EW = px(l_out - l_in);
      cv::Mat end = patch(r, r.below(int(photos_.size())), EW, H, 0.2, r.uniform(160, 210), &ch);
      cv::rectangle(end, cv::Rect(px(0.15), px(0.2), EW - px(0.3), px(0.8)), cv::Scalar(40), cv::FILLED);
      cv::rectangle(end, cv::Rect(px(0.1), px(1.3), px(0.25), px(0.2)), cv::Scalar(230), cv::FILLED);
      cv::rectangle(end, cv::Rect(EW - px(0.35), px(1.3), px(0.25), px(0.2)), cv::Scalar(230), cv::FILLED);
      int end_tex = add_texture(end, ch);
      for (double ea : {a, a + vl}) {
        Surface e = v;
        e.u = side * nl;
        e.width = l_out - l_in;
        e.origin = at(ea, side * l_in, z1);
        e.rect = {0, 0, EW, H};
        e.texture = end_tex;
        d_.surfaces.push_back(e);
      }
    }
  }
  // Street lamps on alternate sides, by the facades; their heads light the street at night.
  for (double a = 8; a < s.length - 2; a += 30) {
    int side = int(std::lround(a / 30)) % 2 == 0 ? +1 : -1;
    Surface post;
    post.kind = SurfaceKind::lamp;
    post.street = int(i);
    post.side = side;
    post.u = nl;
    post.v = -up;
    post.width = 0.16;
    post.height = 5.0;
    post.origin = at(a, side * (hw - 0.25) - 0.08, 5.0);
    post.rect = {0, 0, d_.textures[size_t(lamp_post_tex_)].levels[0].cols,
                 d_.textures[size_t(lamp_post_tex_)].levels[0].rows};
    post.texture = lamp_post_tex_;
    d_.surfaces.push_back(post);
    Surface head = post;
    head.width = 0.6;
    head.height = 0.25;
    head.origin = at(a, side * (hw - 0.25) - 0.3, 5.2);
    head.texture = lamp_head_tex_;
    head.rect = {0, 0, d_.textures[size_t(lamp_head_tex_)].levels[0].cols,
                 d_.textures[size_t(lamp_head_tex_)].levels[0].rows};
    head.emissive = true;
    d_.surfaces.push_back(head);
  }
  // The road, in tiles of 10 m sharing one texture per street.
  {
    int W = px(10), H = px(s.width);
    double ch = 0;
    // Mirrored halves, so that consecutive tiles meet without a seam.
    cv::Mat half = patch(r, r.below(int(photos_.size())), W / 2, H, 0.22, 72, &ch, 0.4, 0.9), flipped, road;
    cv::flip(half, flipped, 1);
    cv::hconcat(half, flipped, road);
    if (road.cols < W) cv::copyMakeBorder(road, road, 0, 0, 0, W - road.cols, cv::BORDER_REFLECT);
    cv::GaussianBlur(road, road, {0, 0}, 1.0);
    cv::rectangle(road, cv::Rect(px(3.5), px(hw - 0.075), px(3), std::max(1, px(0.15))), cv::Scalar(200), cv::FILLED);
    cv::rectangle(road, cv::Rect(0, px(0.5), W, std::max(1, px(0.12))), cv::Scalar(175), cv::FILLED);
    cv::rectangle(road, cv::Rect(0, H - px(0.62), W, std::max(1, px(0.12))), cv::Scalar(175), cv::FILLED);
    cv::rectangle(road, cv::Rect(0, 0, W, px(0.25)), cv::Scalar(125), cv::FILLED);
    cv::rectangle(road, cv::Rect(0, H - px(0.25), W, px(0.25)), cv::Scalar(125), cv::FILLED);
    int tex = add_texture(road, ch);
    for (double a = road0; a < road1 - 1e-9; a += 10) {
      double len = std::min(10.0, road1 - a);
      Surface t;
      t.kind = SurfaceKind::road;
      t.street = int(i);
      t.u = d;
      t.v = -nl;
      t.width = len;
      t.height = s.width;
      t.origin = at(a, hw, 0);
      t.texture = tex;
      t.rect = {0, 0, std::max(1, int(std::lround(W * len / 10))), H};
      d_.surfaces.push_back(t);
    }
  }
  // Walls closing the network's two open ends.
  for (bool at_start : {true, false}) {
    if (at_start ? i != 0 : i + 1 != n) continue;
    Surface w;
    w.kind = SurfaceKind::wall;
    w.street = int(i);
    w.width = s.width;
    w.height = 12;
    w.v = -up;
    w.u = at_start ? nl : Eigen::Vector3d(-nl);
    w.origin = at_start ? at(-2.0, -hw, 12) : at(s.length + 2.0, hw, 12);
    double chroma = 0;
    cv::Mat tex = facade_texture(r, w.width, w.height, &w.windows, &chroma);
    w.rect = {0, 0, tex.cols, tex.rows};
    w.texture = add_texture(tex, chroma);
    d_.surfaces.push_back(w);
  }
}

Result<WorldData> Maker::run() {
  d_.seed = o_.seed;
  d_.ppm = o_.pixels_per_metre;
  d_.catalogue = o_.catalogue;
  for (const Photo& p : photos_) d_.photos.push_back(p.name);
  // The network: a staircase on a grid, each street starting at the previous one's end.
  Rng layout(detail::mix(o_.seed, 0x6c61796f7574ULL));
  Eigen::Vector2d at = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < o_.catalogue.size(); ++i) {
    const StreetSpec& c = o_.catalogue[i];
    Street s;
    s.name = c.name;
    s.items = c.items;
    s.length = c.length;
    s.width = std::round(layout.uniform(12, 16) * 10) / 10;
    s.start = at;
    s.end = at + (i % 2 == 0 ? Eigen::Vector2d(c.length, 0) : Eigen::Vector2d(0, c.length));
    if (i > 0) s.neighbours.push_back(i - 1);
    if (i + 1 < o_.catalogue.size()) s.neighbours.push_back(i + 1);
    at = s.end;
    d_.streets.push_back(s);
  }
  Rng pools(detail::mix(o_.seed, 0x706f6f6c73ULL));
  int np = int(photos_.size());
  // Few window crops for many buildings: the same windows recur down the streets.
  for (int k = 0; k < 10; ++k)
    window_pool_.push_back(patch(pools, pools.below(np), 48, 64, 1.0, 128, nullptr, 0.12, 0.3));
  for (int k = 0; k < 32; ++k) {
    double ch = 0;
    cv::Mat p = patch(pools, pools.below(np), px(1.2), px(1.7), 1.0, pools.uniform(100, 150), &ch, 0.3, 0.8);
    cv::rectangle(p, cv::Rect(0, 0, p.cols, p.rows), cv::Scalar(235), std::max(1, px(0.05)));
    poster_pool_.push_back(add_texture(p, ch));
  }
  double ch = 0;
  lamp_post_tex_ = add_texture(patch(pools, pools.below(np), px(0.16), px(5), 0.2, 45, &ch), ch);
  cv::Mat head = patch(pools, pools.below(np), px(0.6), px(0.25), 0.15, 215, &ch);
  lamp_head_tex_ = add_texture(head, ch);
  for (size_t i = 0; i < d_.streets.size(); ++i) street_surfaces(i);
  return std::move(d_);
}

Result<std::vector<Photo>> load_photos(const fs::path& dir) {
  std::vector<Photo> out;
  for (const char* name : kPhotos) {
    fs::path p = dir / name;
    std::error_code ec;
    if (!fs::is_regular_file(p, ec))
      return Error(Code::not_found,
                   "photograph '{}' not found: install the Debian package opencv-doc "
                   "(apt-get install opencv-doc)",
                   p.string());
    cv::Mat bgr;
    try {
      bgr = cv::imread(p.string(), cv::IMREAD_COLOR);
    } catch (const cv::Exception& e) {
      return Error(Code::invalid, "unable to read photograph '{}': {}", p.string(), e.what());
    }
    if (bgr.empty()) return Error(Code::invalid, "unable to read photograph '{}'", p.string());
    Photo ph;
    ph.name = name;
    cv::cvtColor(bgr, ph.grey, cv::COLOR_BGR2GRAY);
    std::vector<cv::Mat> ch;
    cv::split(bgr, ch);
    cv::Mat rb;
    cv::subtract(ch[2], ch[0], rb, cv::noArray(), CV_32F);
    ph.chroma = rb / 255.0;
    out.push_back(std::move(ph));
  }
  return out;
}

// JSON helpers: vectors as arrays.
nlohmann::json vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
nlohmann::json vec(const Eigen::Vector2d& v) { return {v.x(), v.y()}; }

}  // namespace

namespace detail {

bool decode_texture(Texture& t) {
  cv::Mat g;
  try {
    g = cv::imdecode(cv::Mat(1, int(t.encoded.size()), CV_8U, t.encoded.data()), cv::IMREAD_GRAYSCALE);
    if (g.empty()) return false;
    t.levels.assign(1, g);
    // A pyramid for distant surfaces, so that they are filtered rather than aliased.
    while (t.levels.size() < 4 && std::min(t.levels.back().cols, t.levels.back().rows) >= 16) {
      cv::Mat next;
      cv::pyrDown(t.levels.back(), next);
      t.levels.push_back(next);
    }
    if (!t.mask_encoded.empty()) {
      t.mask = cv::imdecode(cv::Mat(1, int(t.mask_encoded.size()), CV_8U, t.mask_encoded.data()),
                            cv::IMREAD_GRAYSCALE);
      if (t.mask.size() != g.size()) return false;
    }
  } catch (const cv::Exception&) {
    return false;
  }
  return true;
}

}  // namespace detail

Result<World> World::make(const MakeOptions& options) {
  if (options.catalogue.empty()) return Error(Code::invalid, "empty catalogue");
  for (const StreetSpec& s : options.catalogue)
    if (s.items < 1 || !(s.length >= 20) || s.name.empty())
      return Error(Code::invalid, "bad catalogue entry '{}'", s.name);
  if (!(options.pixels_per_metre >= 10 && options.pixels_per_metre <= 200))
    return Error(Code::invalid, "pixels per metre {} not in [10, 200]", options.pixels_per_metre);
  if (options.jpeg_quality < 10 || options.jpeg_quality > 100)
    return Error(Code::invalid, "JPEG quality {} not in [10, 100]", options.jpeg_quality);
  XMAP_ASSIGN(std::vector<Photo> photos, load_photos(options.photo_dir));
  Maker m(options, std::move(photos));
  XMAP_ASSIGN(WorldData d, m.run());
  return World(std::make_shared<const WorldData>(std::move(d)));
}

uint64_t World::seed() const { return d_->seed; }
double World::pixels_per_metre() const { return d_->ppm; }
const std::vector<Street>& World::streets() const { return d_->streets; }
const std::vector<Surface>& World::surfaces() const { return d_->surfaces; }
const cv::Mat& World::texture(int i) const { return d_->textures.at(size_t(i)).levels[0]; }
size_t World::texture_count() const { return d_->textures.size(); }
const std::vector<std::string>& World::photos() const { return d_->photos; }

std::optional<size_t> World::find_street(std::string_view name) const {
  for (size_t i = 0; i < d_->streets.size(); ++i)
    if (d_->streets[i].name == name) return i;
  return std::nullopt;
}

std::vector<std::string> World::adjacent_products(std::string_view label) const {
  size_t slash = label.rfind('/');
  if (slash == std::string_view::npos) return {};
  auto si = find_street(label.substr(0, slash));
  std::string_view num = label.substr(slash + 1);
  int k = -1;
  auto [p, e] = std::from_chars(num.data(), num.data() + num.size(), k);
  if (!si || e != std::errc() || p != num.data() + num.size() || num.size() < 2) return {};
  const Street& s = d_->streets[*si];
  if (k < 0 || k >= s.items) return {};
  std::vector<std::string> out;
  auto label_of = [](const Street& t, int j) { return fmt::format("{}/{:02d}", t.name, j); };
  if (k > 0) out.push_back(label_of(s, k - 1));
  if (k + 1 < s.items) out.push_back(label_of(s, k + 1));
  for (size_t nb : s.neighbours) {
    const Street& t = d_->streets[nb];
    // Junctions are shared end points: this street's start or end against the other's.
    auto near = [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return (a - b).norm() < 1e-6; };
    for (bool mine_start : {true, false}) {
      if ((mine_start && k != 0) || (!mine_start && k != s.items - 1)) continue;
      const Eigen::Vector2d& j = mine_start ? s.start : s.end;
      if (near(j, t.start)) out.push_back(label_of(t, 0));
      if (near(j, t.end)) out.push_back(label_of(t, t.items - 1));
    }
  }
  return out;
}

namespace {

Status write_file(const fs::path& p, const void* data, size_t n) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(static_cast<const char*>(data), std::streamsize(n));
  f.close();
  if (!f) return Error(Code::io, "unable to write '{}'", p.string());
  return Status::Ok();
}

Result<std::vector<uint8_t>> read_file(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  if (!f) return Error(Code::corruption, "unable to read '{}'", p.string());
  std::vector<uint8_t> out((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (f.bad()) return Error(Code::corruption, "unable to read '{}'", p.string());
  return out;
}

}  // namespace

Status World::save(const fs::path& dir) const {
  std::error_code ec;
  if (fs::exists(dir, ec)) return Error(Code::conflict, "'{}' already exists", dir.string());
  XMAP_ASSIGN(fs::path tmp, detail::make_temp_sibling(dir));
  auto fail = [&](Status s) {
    fs::remove_all(tmp, ec);
    return s;
  };
  fs::create_directories(tmp / "textures", ec);
  if (ec) return fail(Error(Code::io, "unable to create '{}': {}", (tmp / "textures").string(), ec.message()));
  nlohmann::json j;
  j["format"] = "xmap-world 1";
  j["seed"] = d_->seed;
  j["pixels_per_metre"] = d_->ppm;
  j["photos"] = d_->photos;
  j["catalogue"] = nlohmann::json::array();
  for (const StreetSpec& c : d_->catalogue)
    j["catalogue"].push_back({{"name", c.name}, {"items", c.items}, {"length", c.length}});
  j["streets"] = nlohmann::json::array();
  for (const Street& s : d_->streets)
    j["streets"].push_back({{"name", s.name}, {"items", s.items}, {"length", s.length}, {"width", s.width},
                            {"start", vec(s.start)}, {"end", vec(s.end)}, {"neighbours", s.neighbours}});
  j["textures"] = nlohmann::json::array();
  for (const Texture& t : d_->textures) {
    Status ws = write_file(tmp / t.file, t.encoded.data(), t.encoded.size());
    if (!ws.ok()) return fail(ws);
    nlohmann::json tj = {{"file", t.file}, {"chroma", t.chroma}};
    if (!t.mask_file.empty()) {
      ws = write_file(tmp / t.mask_file, t.mask_encoded.data(), t.mask_encoded.size());
      if (!ws.ok()) return fail(ws);
      tj["mask"] = t.mask_file;
    }
    j["textures"].push_back(tj);
  }
  j["surfaces"] = nlohmann::json::array();
  for (const Surface& s : d_->surfaces) {
    nlohmann::json sj = {{"kind", surface_kind_name(s.kind)},
                         {"origin", vec(s.origin)},
                         {"u", vec(s.u)},
                         {"v", vec(s.v)},
                         {"width", s.width},
                         {"height", s.height},
                         {"texture", s.texture},
                         {"rect", {s.rect.x, s.rect.y, s.rect.width, s.rect.height}},
                         {"street", s.street},
                         {"side", s.side},
                         {"state", s.state}};
    if (s.windows.cols > 0)
      sj["windows"] = {s.windows.x0, s.windows.y0, s.windows.pitch_x, s.windows.pitch_y,
                       s.windows.w,  s.windows.h,  s.windows.cols,    s.windows.rows};
    if (s.emissive) sj["emissive"] = true;
    j["surfaces"].push_back(sj);
  }
  std::string text = j.dump(1) + "\n";
  Status st = write_file(tmp / "world.json", text.data(), text.size());
  if (!st.ok()) return fail(st);
  fs::rename(tmp, dir, ec);
  if (ec) return fail(Error(Code::io, "unable to rename '{}' to '{}': {}", tmp.string(), dir.string(), ec.message()));
  return Status::Ok();
}

Result<World> World::load(const fs::path& dir) {
  std::error_code ec;
  fs::path jp = dir / "world.json";
  if (!fs::is_regular_file(jp, ec)) return Error(Code::not_found, "no world at '{}' (no world.json)", dir.string());
  XMAP_ASSIGN(std::vector<uint8_t> bytes, read_file(jp));
  auto bad = [&](std::string_view why) { return Error(Code::corruption, "{}: {}", jp.string(), why); };
  WorldData d;
  try {
    nlohmann::json j = nlohmann::json::parse(bytes.begin(), bytes.end());
    if (j.at("format") != "xmap-world 1") return bad("unknown format");
    d.seed = j.at("seed").get<uint64_t>();
    d.ppm = j.at("pixels_per_metre").get<double>();
    d.photos = j.at("photos").get<std::vector<std::string>>();
    for (const auto& c : j.at("catalogue"))
      d.catalogue.push_back({c.at("name"), c.at("items"), c.at("length")});
    auto v2 = [](const nlohmann::json& a) { return Eigen::Vector2d(a.at(0), a.at(1)); };
    auto v3 = [](const nlohmann::json& a) { return Eigen::Vector3d(a.at(0), a.at(1), a.at(2)); };
    for (const auto& sj : j.at("streets")) {
      Street s;
      s.name = sj.at("name");
      s.items = sj.at("items");
      s.length = sj.at("length");
      s.width = sj.at("width");
      s.start = v2(sj.at("start"));
      s.end = v2(sj.at("end"));
      s.neighbours = sj.at("neighbours").get<std::vector<size_t>>();
      if (s.items < 1 || !(s.length > 0) || !(s.width > 0)) return bad(fmt::format("bad street '{}'", s.name));
      d.streets.push_back(s);
    }
    for (const auto& tj : j.at("textures")) {
      Texture t;
      t.file = tj.at("file");
      t.chroma = tj.at("chroma");
      XMAP_ASSIGN(t.encoded, read_file(dir / t.file));
      if (tj.contains("mask")) {
        t.mask_file = tj.at("mask");
        XMAP_ASSIGN(t.mask_encoded, read_file(dir / t.mask_file));
      }
      if (!detail::decode_texture(t)) return bad(fmt::format("texture '{}' does not decode", t.file));
      d.textures.push_back(std::move(t));
    }
    for (const auto& sj : j.at("surfaces")) {
      Surface s;
      auto kind = parse_kind(sj.at("kind").get<std::string>());
      if (!kind) return bad("unknown surface kind");
      s.kind = *kind;
      s.origin = v3(sj.at("origin"));
      s.u = v3(sj.at("u"));
      s.v = v3(sj.at("v"));
      s.width = sj.at("width");
      s.height = sj.at("height");
      s.texture = sj.at("texture");
      const auto& r = sj.at("rect");
      s.rect = {r.at(0), r.at(1), r.at(2), r.at(3)};
      s.street = sj.at("street");
      s.side = sj.at("side");
      s.state = sj.at("state");
      if (sj.contains("windows")) {
        const auto& w = sj.at("windows");
        s.windows = {w.at(0), w.at(1), w.at(2), w.at(3), w.at(4), w.at(5), w.at(6), w.at(7)};
      }
      s.emissive = sj.value("emissive", false);
      if (s.texture < 0 || size_t(s.texture) >= d.textures.size()) return bad("surface texture out of range");
      const cv::Mat& tex = d.textures[size_t(s.texture)].levels[0];
      if (s.rect.width <= 0 || s.rect.height <= 0 || (s.rect & cv::Rect(0, 0, tex.cols, tex.rows)) != s.rect)
        return bad("surface rectangle outside its texture");
      if (!(s.width > 0 && s.height > 0) || std::abs(s.u.norm() - 1) > 1e-6 || std::abs(s.v.norm() - 1) > 1e-6)
        return bad("bad surface geometry");
      if (s.street >= int(d.streets.size())) return bad("surface street out of range");
      d.surfaces.push_back(s);
    }
  } catch (const nlohmann::json::exception& e) {
    return bad(e.what());
  }
  if (d.streets.empty()) return bad("no street");
  return World(std::make_shared<const WorldData>(std::move(d)));
}

namespace detail {

// A fresh directory beside `dir` (same file system, so rename() is atomic).
Result<fs::path> make_temp_sibling(const fs::path& dir) {
  fs::path parent = dir.parent_path().empty() ? fs::path(".") : dir.parent_path();
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) return Error(Code::invalid, "'{}' is not a directory", parent.string());
  std::string tmpl = (parent / (dir.filename().string() + ".tmp-XXXXXX")).string();
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  if (!::mkdtemp(buf.data())) return Error(Code::io, "unable to create a directory beside '{}'", dir.string());
  return fs::path(buf.data());
}

}  // namespace detail
}  // namespace xmap::world
