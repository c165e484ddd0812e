#include "analysis.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include "mlpgr/curvature.hpp"
#include "mlpgr/errors.hpp"

namespace mlpgr::postproc {

namespace {

/// A uniform bucket grid over a point set for radius queries (cell size = the query radius, so a query
/// looks at 3 x 3 cells). Periodic x is handled by ghost copies of the points within one cell of either
/// end of the period, each remembering its original index; offsets returned are then the minimum-image
/// ones as long as the radius is below half the period.
class PointGrid {
 public:
  PointGrid(std::span<const Vec2> points, double cell, double period) : cell_(cell) {
    for (std::size_t i = 0; i < points.size(); ++i) {
      pts_.push_back(points[i]);
      orig_.push_back(i);
    }
    if (period > 0.0 && !points.empty()) {
      double lo = std::numeric_limits<double>::infinity();
      for (const auto& p : points) lo = std::min(lo, p.x());
      const double hi = lo + period;
      for (std::size_t i = 0; i < points.size(); ++i) {
        if (points[i].x() < lo + cell) {
          pts_.emplace_back(points[i].x() + period, points[i].y());
          orig_.push_back(i);
        }
        if (points[i].x() > hi - cell) {
          pts_.emplace_back(points[i].x() - period, points[i].y());
          orig_.push_back(i);
        }
      }
    }
    if (pts_.empty()) return;
    lo_ = pts_[0];
    Vec2 hi = pts_[0];
    for (const auto& p : pts_) {
      lo_ = lo_.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    nx_ = static_cast<long>(std::floor((hi.x() - lo_.x()) / cell_)) + 1;
    ny_ = static_cast<long>(std::floor((hi.y() - lo_.y()) / cell_)) + 1;
    start_.assign(static_cast<std::size_t>(nx_ * ny_) + 1, 0);
    std::vector<long> c(pts_.size());
    for (std::size_t i = 0; i < pts_.size(); ++i) {
      c[i] = cell_of(pts_[i]);
      ++start_[static_cast<std::size_t>(c[i]) + 1];
    }
    for (std::size_t k = 1; k < start_.size(); ++k) start_[k] += start_[k - 1];
    std::vector<std::size_t> fill(start_.begin(), start_.end() - 1);
    items_.resize(pts_.size());
    for (std::size_t i = 0; i < pts_.size(); ++i) items_[fill[static_cast<std::size_t>(c[i])]++] = i;
  }

  /// Calls f(original index, point - x) for every point within `radius` (<= cell) of x.
  template <class F>
  void for_each_near(const Vec2& x, double radius, F&& f) const {
    if (pts_.empty()) return;
    const long ix = static_cast<long>(std::floor((x.x() - lo_.x()) / cell_));
    const long iy = static_cast<long>(std::floor((x.y() - lo_.y()) / cell_));
    const double r2 = radius * radius;
    for (long cy = std::max(0L, iy - 1); cy <= std::min(ny_ - 1, iy + 1); ++cy) {
      for (long cx = std::max(0L, ix - 1); cx <= std::min(nx_ - 1, ix + 1); ++cx) {
        const auto k = static_cast<std::size_t>(cy * nx_ + cx);
        for (std::size_t a = start_[k]; a < start_[k + 1]; ++a) {
          const std::size_t i = items_[a];
          const Vec2 d = pts_[i] - x;
          if (d.squaredNorm() < r2) f(orig_[i], d);
        }
      }
    }
  }

 private:
  long cell_of(const Vec2& p) const {
    const long ix = std::clamp(static_cast<long>(std::floor((p.x() - lo_.x()) / cell_)), 0L, nx_ - 1);
    const long iy = std::clamp(static_cast<long>(std::floor((p.y() - lo_.y()) / cell_)), 0L, ny_ - 1);
    return iy * nx_ + ix;
  }
  double cell_;
  Vec2 lo_{0.0, 0.0};
  long nx_ = 0, ny_ = 0;
  std::vector<Vec2> pts_;
  std::vector<std::size_t> orig_;
  std::vector<std::size_t> start_;
  std::vector<std::size_t> items_;
};

double wrap(double d, double period) { return period > 0.0 ? d - period * std::round(d / period) : d; }

}  // namespace

double quartic_weight(double q) {
  if (q >= 1.0) return 0.0;
  const double q2 = q * q;
  return 1.0 - 6.0 * q2 + 8.0 * q2 * q - 3.0 * q2 * q2;
}

double region_perimeter(std::span<const Vec2> positions, std::span<const double> in_region, double spacing) {
  if (positions.size() != in_region.size()) throw InputError("region_perimeter: sizes differ");
  if (!(spacing > 0.0)) throw InputError("region_perimeter: spacing must be > 0");
  // h = 3.75 spacing: measured in tests/postproc/metrics.cpp as the balance between the lattice ripples
  // of the contour (which lengthen it; 2 % too long at h = 2 spacing) and the O(h^2 kappa) inward shift
  // of a curved contour (which shortens it; ellipse tips 0.6 % short at h = 4.5 spacing).
  const double h = 3.75 * spacing;
  const double step = 0.5 * spacing;
  bool any = false;
  Vec2 lo{0.0, 0.0}, hi{0.0, 0.0};
  for (std::size_t i = 0; i < positions.size(); ++i) {
    if (!(in_region[i] > 0.0)) continue;
    if (!any) lo = hi = positions[i];
    lo = lo.cwiseMin(positions[i]);
    hi = hi.cwiseMax(positions[i]);
    any = true;
  }
  if (!any) return 0.0;
  // Grid nodes padded past the region by h + 2 steps, so the contour is closed inside the grid.
  const double pad = h + 2.0 * step;
  lo.array() -= pad;
  hi.array() += pad;
  const long nx = static_cast<long>(std::ceil((hi.x() - lo.x()) / step)) + 1;
  const long ny = static_cast<long>(std::ceil((hi.y() - lo.y()) / step)) + 1;
  // Only particles that can reach the grid matter.
  std::vector<Vec2> pts;
  std::vector<double> ind;
  for (std::size_t i = 0; i < positions.size(); ++i) {
    const Vec2& p = positions[i];
    if (p.x() > lo.x() - h && p.x() < lo.x() + static_cast<double>(nx) * step + h && p.y() > lo.y() - h &&
        p.y() < lo.y() + static_cast<double>(ny) * step + h) {
      pts.push_back(p);
      ind.push_back(in_region[i]);
    }
  }
  const PointGrid grid(pts, h, 0.0);
  std::vector<double> c(static_cast<std::size_t>(nx * ny), 0.0);
  for (long j = 0; j < ny; ++j) {
    for (long i = 0; i < nx; ++i) {
      const Vec2 x{lo.x() + static_cast<double>(i) * step, lo.y() + static_cast<double>(j) * step};
      double sw = 0.0, swi = 0.0;
      grid.for_each_near(x, h, [&](std::size_t k, const Vec2& d) {
        const double w = quartic_weight(d.norm() / h);
        sw += w;
        swi += w * ind[k];
      });
      c[static_cast<std::size_t>(j * nx + i)] = sw > 0.0 ? swi / sw : 0.0;
    }
  }
  // Marching squares, level 0.5: corners in order (0,0), (1,0), (1,1), (0,1); edge e joins corner e and
  // corner e+1 (mod 4). Each crossed edge gets the linearly interpolated crossing point.
  constexpr double level = 0.5;
  double perimeter = 0.0;
  const Vec2 corner_offset[4] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  for (long j = 0; j + 1 < ny; ++j) {
    for (long i = 0; i + 1 < nx; ++i) {
      double v[4];
      v[0] = c[static_cast<std::size_t>(j * nx + i)];
      v[1] = c[static_cast<std::size_t>(j * nx + i + 1)];
      v[2] = c[static_cast<std::size_t>((j + 1) * nx + i + 1)];
      v[3] = c[static_cast<std::size_t>((j + 1) * nx + i)];
      bool in[4];
      int count = 0;
      for (int k = 0; k < 4; ++k) count += (in[k] = v[k] > level) ? 1 : 0;
      if (count == 0 || count == 4) continue;
      Vec2 cross[4] = {Vec2::Zero(), Vec2::Zero(), Vec2::Zero(), Vec2::Zero()};
      bool crossed[4] = {false, false, false, false};
      for (int e = 0; e < 4; ++e) {
        const int a = e, b = (e + 1) % 4;
        crossed[e] = in[a] != in[b];
        if (crossed[e]) {
          const double t = (level - v[a]) / (v[b] - v[a]);
          cross[e] = (corner_offset[a] + t * (corner_offset[b] - corner_offset[a])) * step;
        }
      }
      if (count == 2 && in[0] == in[2]) {
        // Saddle: cut off the two corners whose state differs from the cell centre's.
        const bool centre_in = 0.25 * (v[0] + v[1] + v[2] + v[3]) > level;
        for (int k = 0; k < 4; ++k) {
          if (in[k] != centre_in) perimeter += (cross[k] - cross[(k + 3) % 4]).norm();
        }
        continue;
      }
      Vec2 ends[2] = {Vec2::Zero(), Vec2::Zero()};
      int n = 0;
      for (int e = 0; e < 4; ++e) {
        if (crossed[e]) ends[n++] = cross[e];
      }
      perimeter += (ends[0] - ends[1]).norm();
    }
  }
  return perimeter;
}

InterfaceRegion interface_region(const store::Snapshot& s, std::uint8_t phase, double spacing) {
  InterfaceRegion out;
  // 1. Interface points, with the ones closer than 0.3 spacing merged into their mean.
  std::vector<Vec2> raw;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s.kind[i] == Kind::fluid && s.interface[i] != 0) raw.push_back(s.position[i]);
  }
  if (raw.size() < 4) return out;
  const double merge = 0.3 * spacing, reach = 3.0 * spacing;
  std::vector<Vec2> pts;
  {
    const PointGrid g(raw, merge, 0.0);
    std::vector<char> taken(raw.size(), 0);
    for (std::size_t i = 0; i < raw.size(); ++i) {
      if (taken[i]) continue;
      Vec2 sum{0.0, 0.0};
      int n = 0;
      g.for_each_near(raw[i], merge, [&](std::size_t j, const Vec2&) {
        if (taken[j]) return;
        taken[j] = 1;
        sum += raw[j];
        ++n;
      });
      pts.push_back(sum / n);
    }
  }
  const std::size_t n = pts.size();
  if (n < 4) return out;
  // 2. Two curve neighbours per point: the nearest, and the nearest seen under more than 60 degrees
  // from it.
  const PointGrid g(pts, reach, 0.0);
  constexpr std::size_t none = static_cast<std::size_t>(-1);
  std::vector<std::array<std::size_t, 2>> nb(n, {none, none});
  for (std::size_t i = 0; i < n; ++i) {
    double best = std::numeric_limits<double>::infinity();
    Vec2 da{0.0, 0.0};
    g.for_each_near(pts[i], reach, [&](std::size_t j, const Vec2& d) {
      if (j != i && d.squaredNorm() < best) {
        best = d.squaredNorm();
        nb[i][0] = j;
        da = d;
      }
    });
    if (nb[i][0] == none) return out;
    best = std::numeric_limits<double>::infinity();
    g.for_each_near(pts[i], reach, [&](std::size_t j, const Vec2& d) {
      if (j == i || j == nb[i][0]) return;
      if (d.dot(da) < 0.5 * d.norm() * da.norm() && d.squaredNorm() < best) {
        best = d.squaredNorm();
        nb[i][1] = j;
      }
    });
    if (nb[i][1] == none) return out;
  }
  const auto links = [&](std::size_t a, std::size_t b) { return nb[a][0] == b || nb[a][1] == b; };
  // 3. Loops: follow the links; every link must be mutual and every loop must close.
  std::vector<char> seen(n, 0);
  for (std::size_t start = 0; start < n; ++start) {
    if (seen[start]) continue;
    std::vector<std::size_t> loop{start};
    seen[start] = 1;
    std::size_t prev = start, cur = nb[start][0];
    while (cur != start) {
      if (seen[cur] || !links(cur, prev)) return out;
      seen[cur] = 1;
      loop.push_back(cur);
      const std::size_t next = nb[cur][0] == prev ? nb[cur][1] : nb[cur][0];
      prev = cur;
      cur = next;
    }
    if (!links(start, prev) || loop.size() < 4) return out;
    std::vector<Vec2> poly;
    poly.reserve(loop.size());
    for (const auto k : loop) poly.push_back(pts[k]);
    out.loops.push_back(std::move(poly));
  }
  // 4. Orientation: the fluid of `phase` on the left, by the vote of the nearby non-interface particles.
  std::vector<Vec2> bulk;
  std::vector<char> mine;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s.kind[i] != Kind::fluid || s.interface[i] != 0) continue;
    bulk.push_back(s.position[i]);
    mine.push_back(s.phase[i] == phase ? 1 : 0);
  }
  const double vote_r = 1.5 * spacing;
  const PointGrid bg(bulk, vote_r, 0.0);
  double area2 = 0.0;
  Vec2 moment6{0.0, 0.0};
  for (auto& poly : out.loops) {
    const std::size_t m = poly.size();
    long vote = 0;
    for (std::size_t k = 0; k < m; ++k) {
      const Vec2 t = poly[(k + 1) % m] - poly[(k + m - 1) % m];
      const Vec2 left{-t.y(), t.x()};
      bg.for_each_near(poly[k], vote_r, [&](std::size_t j, const Vec2& d) {
        const bool on_left = d.dot(left) > 0.0;
        vote += (on_left == (mine[j] != 0)) ? 1 : -1;
      });
    }
    if (vote < 0) std::reverse(poly.begin(), poly.end());
    for (std::size_t k = 0; k < m; ++k) {
      const Vec2& a = poly[k];
      const Vec2& b = poly[(k + 1) % m];
      const double cr = a.x() * b.y() - b.x() * a.y();
      area2 += cr;
      moment6 += (a + b) * cr;
      out.perimeter += (b - a).norm();
    }
  }
  out.area = 0.5 * area2;
  if (!(out.area > 0.0)) return out;
  out.centroid = moment6 / (3.0 * area2);
  out.closed = true;
  return out;
}

Vec2 region_mean_velocity(const store::Snapshot& s, std::uint8_t phase, const std::vector<std::vector<Vec2>>& loops,
                          double spacing) {
  std::vector<Vec2> src, vel;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s.kind[i] == Kind::fluid && (s.phase[i] == phase || s.interface[i] != 0)) {
      src.push_back(s.position[i]);
      vel.push_back(s.velocity[i]);
    }
  }
  const double h = 2.0 * spacing, step = 0.25 * spacing;
  const PointGrid g(src, h, 0.0);
  double y_lo = std::numeric_limits<double>::infinity(), y_hi = -y_lo;
  for (const auto& poly : loops) {
    for (const auto& p : poly) {
      y_lo = std::min(y_lo, p.y());
      y_hi = std::max(y_hi, p.y());
    }
  }
  Vec2 sum{0.0, 0.0};
  double weight = 0.0;
  std::vector<double> xs;
  const long rows = static_cast<long>(std::ceil((y_hi - y_lo) / step));
  for (long r = 0; r < rows; ++r) {
    const double y = y_lo + (static_cast<double>(r) + 0.5) * step;
    xs.clear();
    for (const auto& poly : loops) {
      for (std::size_t k = 0; k < poly.size(); ++k) {
        const Vec2& a = poly[k];
        const Vec2& b = poly[(k + 1) % poly.size()];
        if ((a.y() <= y) != (b.y() <= y)) xs.push_back(a.x() + (y - a.y()) / (b.y() - a.y()) * (b.x() - a.x()));
      }
    }
    std::sort(xs.begin(), xs.end());
    for (std::size_t k = 0; k + 1 < xs.size(); k += 2) {
      const double width = xs[k + 1] - xs[k];
      const long cells = std::max(1L, static_cast<long>(std::ceil(width / step)));
      const double w_cell = width / static_cast<double>(cells) * step;
      for (long c = 0; c < cells; ++c) {
        const Vec2 x{xs[k] + (static_cast<double>(c) + 0.5) * width / static_cast<double>(cells), y};
        double sw = 0.0;
        Vec2 su{0.0, 0.0};
        g.for_each_near(x, h, [&](std::size_t j, const Vec2& d) {
          const double w = quartic_weight(d.norm() / h);
          sw += w;
          su += w * vel[j];
        });
        if (sw > 0.0) {
          sum += w_cell * su / sw;
          weight += w_cell;
        }
      }
    }
  }
  return weight > 0.0 ? Vec2(sum / weight) : Vec2(0.0, 0.0);
}

FluidMetrics fluid_metrics(const store::Snapshot& s, std::uint8_t phase, double spacing) {
  FluidMetrics m;
  std::vector<Vec2> pts;
  std::vector<double> fraction;
  std::size_t count = 0;
  double volume = 0.0;
  Vec2 sx{0.0, 0.0}, su{0.0, 0.0};
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s.kind[i] != Kind::fluid) continue;
    m.max_speed = std::max(m.max_speed, s.velocity[i].norm());
    pts.push_back(s.position[i]);
    // The interface passes through the interface particles' centres: half of each one's cell
    // lies in either fluid.
    const bool mine = s.phase[i] == phase;
    const double f = s.interface[i] != 0 ? 0.5 : (mine ? 1.0 : 0.0);
    fraction.push_back(f);
    if (mine) ++count;
    volume += f;
    sx += f * s.position[i];
    su += f * s.velocity[i];
  }
  if (count == 0) {
    throw InputError("snapshot at step " + std::to_string(s.header.step) + " has no fluid particle of phase " +
                     std::to_string(phase));
  }
  m.area = volume * spacing * spacing;
  const InterfaceRegion region = interface_region(s, phase, spacing);
  if (region.closed && std::abs(region.area - m.area) <= 0.1 * m.area) {
    m.from_interface = true;
    m.area = region.area;
    m.centroid = region.centroid;
    m.velocity = region_mean_velocity(s, phase, region.loops, spacing);
    m.circularity = 2.0 * std::sqrt(std::numbers::pi * m.area) / region.perimeter;
    return m;
  }
  m.centroid = sx / volume;
  m.velocity = su / volume;
  const double perimeter = region_perimeter(pts, fraction, spacing);
  m.circularity = perimeter > 0.0 ? 2.0 * std::sqrt(std::numbers::pi * m.area) / perimeter : 0.0;
  return m;
}

std::vector<Vec2> interface_points(const store::Snapshot& s, int phase) {
  std::vector<Vec2> out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s.kind[i] == Kind::fluid && s.interface[i] != 0 && (phase < 0 || s.phase[i] == phase)) {
      out.push_back(s.position[i]);
    }
  }
  return out;
}

double interface_elevation(std::span<const Vec2> points, double x, double spacing, double period) {
  double r = 2.5 * spacing;
  for (int attempt = 0; attempt < 4; ++attempt, r *= 2.0) {
    // Normal equations of the weighted fit in the scaled variable q = d / r (conditioned like a unit
    // interval): M = sum w [1 q q^2]^T [1 q q^2], rhs = sum w y [1 q q^2].
    double m[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
    double b[3] = {0, 0, 0};
    int n = 0;
    for (const auto& p : points) {
      const double q = wrap(p.x() - x, period) / r;
      if (std::abs(q) >= 1.0) continue;
      const double w = quartic_weight(std::abs(q));
      const double basis[3] = {1.0, q, q * q};
      for (int a = 0; a < 3; ++a) {
        for (int c = 0; c < 3; ++c) m[a][c] += w * basis[a] * basis[c];
        b[a] += w * basis[a] * p.y();
      }
      ++n;
    }
    if (n < 4) continue;
    // Cramer's rule for a0 (3 x 3).
    auto det3 = [](const double a[3][3]) {
      return a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) +
             a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    };
    const double det = det3(m);
    if (!(std::abs(det) > 1e-12 * std::pow(m[0][0], 3))) continue;
    double m0[3][3];
    for (int a = 0; a < 3; ++a) {
      m0[a][0] = b[a];
      m0[a][1] = m[a][1];
      m0[a][2] = m[a][2];
    }
    return det3(m0) / det;
  }
  throw InputError("no interface particles around x = " + std::to_string(x) +
                   " (expected at least 4 within 20 particle spacings)");
}

std::vector<InterfaceRow> interface_rows(const store::Snapshot& s, double spacing, double period) {
  const double radius = 3.5 * spacing;
  std::vector<std::size_t> fluid;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s.kind[i] == Kind::fluid) fluid.push_back(i);
  }
  std::vector<Vec2> pos;
  pos.reserve(fluid.size());
  for (const auto i : fluid) pos.push_back(s.position[i]);
  const PointGrid grid(pos, radius, period);
  std::vector<InterfaceRow> rows;
  std::vector<Vec2> offsets;
  for (std::size_t a = 0; a < fluid.size(); ++a) {
    const std::size_t i = fluid[a];
    if (s.interface[i] == 0) continue;
    offsets.clear();
    Vec2 towards_other{0.0, 0.0}, towards_zero{0.0, 0.0};
    int n_other = 0, n_zero = 0;
    grid.for_each_near(s.position[i], radius, [&](std::size_t b, const Vec2& d) {
      const std::size_t j = fluid[b];
      if (s.phase[j] != 0) {
        towards_other += d;
        ++n_other;
      } else {
        towards_zero += d;
        ++n_zero;
      }
      if (j != i && s.interface[j] != 0) offsets.push_back(d);
    });
    Vec2 side{0.0, 0.0};
    if (n_other > 0) side += towards_other / n_other;
    if (n_zero > 0) side -= towards_zero / n_zero;
    const CurveFit fit = fit_interface_curve(offsets, radius, side);
    rows.push_back({s.position[i], fit.ok ? fit.kappa : 0.0, fit.ok ? fit.normal : Vec2{0.0, 0.0}});
  }
  return rows;
}

std::pair<double, double> interface_extremes(const store::Snapshot& s) {
  const auto pts = interface_points(s, -1);
  if (pts.empty()) {
    throw InputError("snapshot at step " + std::to_string(s.header.step) + " has no interface particle");
  }
  double lo = pts[0].y(), hi = pts[0].y();
  for (const auto& p : pts) {
    lo = std::min(lo, p.y());
    hi = std::max(hi, p.y());
  }
  return {lo, hi};
}

ProfileField parse_profile_field(const std::string& name) {
  if (name == "pressure") return ProfileField::pressure;
  if (name == "speed") return ProfileField::speed;
  if (name == "velocity_x") return ProfileField::velocity_x;
  if (name == "velocity_y") return ProfileField::velocity_y;
  throw InputError("--field: expected pressure, speed, velocity_x or velocity_y, got '" + name + "'");
}

std::vector<ProfileSample> sample_profile(const store::Snapshot& s, const Vec2& from, const Vec2& to, int samples,
                                          ProfileField field, double spacing, double period) {
  if (samples < 2) throw InputError("--samples: expected at least 2, got " + std::to_string(samples));
  const double h = 2.0 * spacing;
  std::vector<std::size_t> fluid;
  std::vector<Vec2> pos;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s.kind[i] == Kind::fluid) {
      fluid.push_back(i);
      pos.push_back(s.position[i]);
    }
  }
  const PointGrid grid(pos, h, period);
  const store::ExtraData* other = s.find_extra("pressure_other");
  if (other != nullptr && (other->components != 1 || other->values.size() != s.size())) other = nullptr;
  std::vector<ProfileSample> out;
  const double length = (to - from).norm();
  for (int k = 0; k < samples; ++k) {
    const double t = static_cast<double>(k) / (samples - 1);
    ProfileSample ps;
    ps.s = t * length;
    ps.position = from + t * (to - from);
    // Phase of the nearest fluid particle that is not an interface particle (the interface passes
    // through the centres of the interface layer, which belongs to one phase, so the nearest
    // particle of any kind would give that phase half a spacing too much); of the nearest fluid
    // particle when no such particle is within reach.
    double best = std::numeric_limits<double>::infinity(), best_any = best;
    int phase = -1, phase_any = -1;
    grid.for_each_near(ps.position, h, [&](std::size_t b, const Vec2& d) {
      const double d2 = d.squaredNorm();
      if (d2 < best_any) {
        best_any = d2;
        phase_any = s.phase[fluid[b]];
      }
      if (s.interface[fluid[b]] == 0 && d2 < best) {
        best = d2;
        phase = s.phase[fluid[b]];
      }
    });
    if (phase < 0) phase = phase_any;
    if (phase < 0) {
      ps.value = std::numeric_limits<double>::quiet_NaN();
      out.push_back(ps);
      continue;
    }
    // Pressure: linear weighted least squares over the phase's particles and the other phase's
    // interface particles (which carry this phase's pressure as pressure_other), exact for a
    // pressure linear in each phase next to walls and at the interface; Shepard where that
    // fit is singular, and for the velocity.
    double sw = 0.0, sp = 0.0;
    Vec2 su{0.0, 0.0};
    Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
    grid.for_each_near(ps.position, h, [&](std::size_t b, const Vec2& d) {
      const std::size_t j = fluid[b];
      const bool own = s.phase[j] == phase;
      const bool carries = !own && other != nullptr && s.interface[j] != 0;
      if (!own && !carries) return;
      const double w = quartic_weight(d.norm() / h);
      const double pj = own ? s.pressure[j] : other->values[j];
      const Eigen::Vector3d basis(1.0, d.x() / h, d.y() / h);
      m += w * basis * basis.transpose();
      rhs += w * pj * basis;
      if (!own) return;
      sw += w;
      sp += w * pj;
      su += w * s.velocity[j];
    });
    if (!(sw > 0.0)) {
      ps.value = std::numeric_limits<double>::quiet_NaN();
    } else {
      switch (field) {
        case ProfileField::pressure: {
          ps.value = sp / sw;
          const Eigen::LDLT<Eigen::Matrix3d> ldlt(m);
          if (ldlt.info() == Eigen::Success && ldlt.isPositive() && ldlt.vectorD().minCoeff() > 1e-8 * m.trace()) {
            ps.value = ldlt.solve(rhs)[0];
          }
          break;
        }
        case ProfileField::speed: ps.value = (su / sw).norm(); break;
        case ProfileField::velocity_x: ps.value = su.x() / sw; break;
        case ProfileField::velocity_y: ps.value = su.y() / sw; break;
      }
    }
    out.push_back(ps);
  }
  return out;
}

}  // namespace mlpgr::postproc
