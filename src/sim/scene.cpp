#include "sim/scene.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace sd::sim {

namespace {
constexpr std::uint32_t kBillboardBit = 0x80000000u;

cv::Vec3f sampleBilinear(const cv::Mat& img, double u, double v) {
  const double fx = u - 0.5, fy = v - 0.5;
  const int x0 = std::clamp(static_cast<int>(std::floor(fx)), 0, img.cols - 1);
  const int y0 = std::clamp(static_cast<int>(std::floor(fy)), 0, img.rows - 1);
  const int x1 = std::min(x0 + 1, img.cols - 1), y1 = std::min(y0 + 1, img.rows - 1);
  const float tx = static_cast<float>(std::clamp(fx - x0, 0.0, 1.0)),
              ty = static_cast<float>(std::clamp(fy - y0, 0.0, 1.0));
  const auto* r0 = img.ptr<cv::Vec3b>(y0);
  const auto* r1 = img.ptr<cv::Vec3b>(y1);
  cv::Vec3f out;
  for (int k = 0; k < 3; ++k)
    out[k] =
        (r0[x0][k] * (1 - tx) + r0[x1][k] * tx) * (1 - ty) + (r1[x0][k] * (1 - tx) + r1[x1][k] * tx) * ty;
  return out;
}
}  // namespace

Scene::Scene(std::shared_ptr<const World> world, std::uint64_t traversal_seed) : world_(std::move(world)) {
  boxes_ = world_->boxes();
  cars_ = world_->parkedCars(traversal_seed);
  boxes_.insert(boxes_.end(), cars_.begin(), cars_.end());
  index();
}

void Scene::index() {
  struct Aabb {
    double x0, y0, x1, y1;
  };
  std::vector<Aabb> bb;
  std::vector<std::uint32_t> ids;
  auto addBox = [&](const Box& b, std::uint32_t id) {
    const double ex = std::abs(b.ex.x()) * b.hx + std::abs(b.ey.x()) * b.hy;
    const double ey = std::abs(b.ex.y()) * b.hx + std::abs(b.ey.y()) * b.hy;
    bb.push_back({b.c.x() - ex, b.c.y() - ey, b.c.x() + ex, b.c.y() + ey});
    ids.push_back(id);
    z_top_ = std::max(z_top_, b.z1);
  };
  for (std::size_t i = 0; i < boxes_.size(); ++i) addBox(boxes_[i], static_cast<std::uint32_t>(i));
  const auto& bbs = world_->billboards();
  for (std::size_t i = 0; i < bbs.size(); ++i) {
    const Billboard& b = bbs[i];
    const double ex = std::abs(b.e.x()) * b.hw, ey = std::abs(b.e.y()) * b.hw;
    bb.push_back({b.c.x() - ex, b.c.y() - ey, b.c.x() + ex, b.c.y() + ey});
    ids.push_back(static_cast<std::uint32_t>(i) | kBillboardBit);
    z_top_ = std::max(z_top_, b.z1);
  }
  double X0 = -1, Y0 = -1, X1 = 1, Y1 = 1;
  for (const Aabb& a : bb) {
    X0 = std::min(X0, a.x0);
    Y0 = std::min(Y0, a.y0);
    X1 = std::max(X1, a.x1);
    Y1 = std::max(Y1, a.y1);
  }
  x0_ = X0 - 1;
  y0_ = Y0 - 1;
  nx_ = static_cast<int>(std::ceil((X1 + 1 - x0_) / cell_));
  ny_ = static_cast<int>(std::ceil((Y1 + 1 - y0_) / cell_));
  std::vector<std::vector<std::uint32_t>> cells(static_cast<std::size_t>(nx_) * ny_);
  for (std::size_t k = 0; k < bb.size(); ++k) {
    const int cx0 = static_cast<int>((bb[k].x0 - x0_) / cell_),
              cx1 = static_cast<int>((bb[k].x1 - x0_) / cell_);
    const int cy0 = static_cast<int>((bb[k].y0 - y0_) / cell_),
              cy1 = static_cast<int>((bb[k].y1 - y0_) / cell_);
    for (int cy = cy0; cy <= cy1; ++cy)
      for (int cx = cx0; cx <= cx1; ++cx) cells[static_cast<std::size_t>(cy) * nx_ + cx].push_back(ids[k]);
  }
  cell_start_.assign(cells.size() + 1, 0);
  for (std::size_t c = 0; c < cells.size(); ++c) {
    cell_start_[c + 1] = cell_start_[c] + static_cast<std::uint32_t>(cells[c].size());
    items_.insert(items_.end(), cells[c].begin(), cells[c].end());
  }
}

bool Scene::hitBox(const Box& b, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_best,
                   Hit& h) const {
  const double rx = o.x() - b.c.x(), ry = o.y() - b.c.y();
  const double ox = rx * b.ex.x() + ry * b.ex.y(), oy = rx * b.ey.x() + ry * b.ey.y();
  const double dx = d.x() * b.ex.x() + d.y() * b.ex.y(), dy = d.x() * b.ey.x() + d.y() * b.ey.y();
  double tn = -std::numeric_limits<double>::infinity(), tf = std::numeric_limits<double>::infinity();
  int axis = -1;
  double sgn = 0;
  auto slab = [&](double oo, double dd, double lo, double hi, int ax) {
    if (std::abs(dd) < 1e-12) return oo >= lo && oo <= hi;
    double t0 = (lo - oo) / dd, t1 = (hi - oo) / dd;
    double s = -1;
    if (t0 > t1) {
      std::swap(t0, t1);
      s = 1;
    }
    if (t0 > tn) {
      tn = t0;
      axis = ax;
      sgn = s;
    }
    tf = std::min(tf, t1);
    return tn <= tf;
  };
  if (!slab(ox, dx, -b.hx, b.hx, 0) || !slab(oy, dy, -b.hy, b.hy, 1) || !slab(o.z(), d.z(), b.z0, b.z1, 2))
    return false;
  if (tn <= 1e-6 || tn >= t_best) return false;
  h.kind = Hit::kObject;
  h.t = tn;
  h.p = o + tn * d;
  h.mat = b.mat;
  h.lit_window = false;
  if (axis == 0) {
    h.n = Eigen::Vector3d(sgn * b.ex.x(), sgn * b.ex.y(), 0);
  } else if (axis == 1) {
    h.n = Eigen::Vector3d(sgn * b.ey.x(), sgn * b.ey.y(), 0);
  } else {
    h.n = Eigen::Vector3d(0, 0, sgn);
  }
  if (b.mat == Material::kFacade && axis != 2 && b.texture >= 0) {
    const FacadeTexture& tx = world_->facades()[static_cast<std::size_t>(b.texture)];
    const double lx = ox + tn * dx, ly = oy + tn * dy;
    double u = axis == 1 ? lx + b.hx : ly + b.hy;
    if ((axis == 1) == (sgn < 0))
      u = (axis == 1 ? 2 * b.hx : 2 * b.hy) - u;  // faces read left to right from outside
    const double up = std::fmod(u * tx.px_per_m, static_cast<double>(tx.bgr.cols));
    const double vp = (b.z1 - h.p.z()) * tx.px_per_m;
    h.albedo = sampleBilinear(tx.bgr, up, vp);
    const int li = std::clamp(static_cast<int>(up), 0, tx.lit.cols - 1),
              lj = std::clamp(static_cast<int>(vp), 0, tx.lit.rows - 1);
    h.lit_window = tx.lit.at<uchar>(lj, li) != 0;
  } else if (b.mat == Material::kFacade) {
    h.mat = Material::kRoof;
    h.albedo = cv::Vec3f(70, 72, 78);
  } else {
    h.albedo = b.colour;
    if (b.mat == Material::kCarBody && axis == 0) h.albedo *= 0.8f;  // bumpers and lights read darker
  }
  return true;
}

bool Scene::hitBillboard(const Billboard& b, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                         double t_best, Hit& h) const {
  const double mx = -b.e.y(), my = b.e.x();  // plane normal
  const double den = d.x() * mx + d.y() * my;
  if (std::abs(den) < 1e-12) return false;
  const double t = ((b.c.x() - o.x()) * mx + (b.c.y() - o.y()) * my) / den;
  if (t <= 1e-6 || t >= t_best) return false;
  const Eigen::Vector3d p = o + t * d;
  if (p.z() < b.z0 || p.z() > b.z1) return false;
  const double u = (p.x() - b.c.x()) * b.e.x() + (p.y() - b.c.y()) * b.e.y() + b.hw;
  if (u < 0 || u > 2 * b.hw) return false;
  const cv::Mat& tex = world_->trees()[static_cast<std::size_t>(b.texture)];
  const double up = u / (2 * b.hw) * tex.cols, vp = (b.z1 - p.z()) / (b.z1 - b.z0) * tex.rows;
  const int ui = std::clamp(static_cast<int>(up), 0, tex.cols - 1),
            vi = std::clamp(static_cast<int>(vp), 0, tex.rows - 1);
  const cv::Vec4b& px = tex.at<cv::Vec4b>(vi, ui);
  if (px[3] < 128) return false;
  h.kind = Hit::kObject;
  h.t = t;
  h.p = p;
  h.mat = Material::kPole;  // shaded like other matte objects
  h.lit_window = false;
  h.n = den < 0 ? Eigen::Vector3d(mx, my, 0) : Eigen::Vector3d(-mx, -my, 0);
  h.albedo = cv::Vec3f(px[0], px[1], px[2]);
  return true;
}

Hit Scene::castGround(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const {
  Hit h;
  h.t = std::numeric_limits<double>::infinity();
  if (d.z() >= -1e-12) return h;
  const RoadGeometry& road = world_->road();
  const double curb = road.options().curb_height_m;
  auto at = [&](double t) { return Eigen::Vector3d(o + t * d); };
  if (o.z() > curb) {
    const double t1 = (o.z() - curb) / -d.z();
    const Eigen::Vector3d p1 = at(t1);
    const GroundInfo g1 = road.ground(p1.x(), p1.y());
    if (!g1.road) {
      h.kind = Hit::kRaised;
      h.t = t1;
      h.p = p1;
      h.g = g1;
      return h;
    }
    const double t0 = o.z() / -d.z();
    const Eigen::Vector3d p0 = at(t0);
    const GroundInfo g0 = road.ground(p0.x(), p0.y());
    if (g0.road) {
      h.kind = Hit::kRoad;
      h.t = t0;
      h.p = p0;
      h.g = g0;
      h.paint = road.paint(g0);
      return h;
    }
    // The ray passes over the road at curb height and under a raised surface at road level: a curb face.
    double lo = t1, hi = t0;
    for (int k = 0; k < 12; ++k) {
      const double mid = 0.5 * (lo + hi);
      const Eigen::Vector3d pm = at(mid);
      (road.ground(pm.x(), pm.y()).road ? lo : hi) = mid;
    }
    h.kind = Hit::kCurb;
    h.t = hi;
    h.p = at(hi);
    h.g = road.ground(h.p.x(), h.p.y());
    h.n = Eigen::Vector3d(-d.x(), -d.y(), 0).normalized();
    return h;
  }
  const double t0 = o.z() / -d.z();
  h.kind = Hit::kRoad;
  h.t = t0;
  h.p = at(t0);
  h.g = road.ground(h.p.x(), h.p.y());
  h.paint = road.paint(h.g);
  return h;
}

Hit Scene::cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_max) const {
  Hit best = castGround(o, d);
  double t_best = std::min(best.t, t_max);
  if (!(best.t <= t_max)) {
    best = Hit();
    best.t = std::numeric_limits<double>::infinity();
  }
  // Rays leaving upwards cannot hit anything above the tallest object.
  double t_end = t_best;
  if (d.z() > 1e-12) t_end = std::min(t_end, (z_top_ - o.z()) / d.z());
  // Clip to the grid rectangle.
  double tin = 0, tout = t_end;
  const double gx1 = x0_ + nx_ * cell_, gy1 = y0_ + ny_ * cell_;
  auto clip = [&](double oo, double dd, double lo, double hi) {
    if (std::abs(dd) < 1e-15) return oo >= lo && oo <= hi;
    double a = (lo - oo) / dd, b = (hi - oo) / dd;
    if (a > b) std::swap(a, b);
    tin = std::max(tin, a);
    tout = std::min(tout, b);
    return tin <= tout;
  };
  if (!clip(o.x(), d.x(), x0_, gx1) || !clip(o.y(), d.y(), y0_, gy1)) return best;
  const double px = o.x() + tin * d.x(), py = o.y() + tin * d.y();
  int ix = std::clamp(static_cast<int>((px - x0_) / cell_), 0, nx_ - 1);
  int iy = std::clamp(static_cast<int>((py - y0_) / cell_), 0, ny_ - 1);
  const int sx = d.x() > 0 ? 1 : -1, sy = d.y() > 0 ? 1 : -1;
  const double inf = std::numeric_limits<double>::infinity();
  const double ddx = std::abs(d.x()) > 1e-15 ? cell_ / std::abs(d.x()) : inf;
  const double ddy = std::abs(d.y()) > 1e-15 ? cell_ / std::abs(d.y()) : inf;
  double tmx = std::abs(d.x()) > 1e-15 ? (x0_ + (ix + (sx > 0 ? 1 : 0)) * cell_ - o.x()) / d.x() : inf;
  double tmy = std::abs(d.y()) > 1e-15 ? (y0_ + (iy + (sy > 0 ? 1 : 0)) * cell_ - o.y()) / d.y() : inf;
  const auto& bbs = world_->billboards();
  Hit h;
  while (true) {
    const std::size_t c = static_cast<std::size_t>(iy) * nx_ + ix;
    for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
      const std::uint32_t id = items_[k];
      const bool hit = (id & kBillboardBit) ? hitBillboard(bbs[id & ~kBillboardBit], o, d, t_best, h)
                                            : hitBox(boxes_[id], o, d, t_best, h);
      if (hit) {
        best = h;
        t_best = h.t;
      }
    }
    const double t_next = std::min(tmx, tmy);
    if (t_best <= t_next || t_next > tout) break;
    if (tmx < tmy) {
      ix += sx;
      tmx += ddx;
      if (ix < 0 || ix >= nx_) break;
    } else {
      iy += sy;
      tmy += ddy;
      if (iy < 0 || iy >= ny_) break;
    }
  }
  return best;
}

}  // namespace sd::sim
