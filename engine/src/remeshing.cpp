#include "mlpgr/remeshing.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "mlpgr/errors.hpp"
#include "mlpgr/mls.hpp"
#include "mlpgr/neighbours.hpp"
#include "mlpgr/pressure_equation.hpp"

namespace mlpgr {

namespace {

/// Quadratic MLS shape functions (mls_shape, falling back as it does) at many points over the donors
/// (points donor_x, sorted into `cells`) within `support`, detail::kMlsLanes points at a time: add()
/// queues a point with its donors (CellList::query, in its order) and, when the lanes are full,
/// fits them together with mls_centres (lanes of detail::mls_quadratic_lanes, mls_shape for a lane
/// they decline), which gives each point mls_shape's bits over its donors' offsets. For each point
/// fitted, done(tag, found, phi) is called with the donors' indices and their shape functions;
/// add() and flush() return false when a point had no basis (no donor within the support). Point by
/// point, the fits took 64 % of a remeshing's interpolation (callgrind, bubble at dx = 1/80).
class DonorFits {
 public:
  DonorFits(const CellList& cells, std::span<const Vec2> donor_x, const Domain& domain, double support)
      : cells_(cells), donor_x_(donor_x), domain_(domain), support_(support) {}

  template <class Done>
  bool add(const Vec2& x, std::int64_t tag, const Done& done) {
    x_[count_] = x;
    tag_[count_] = tag;
    found_[count_].clear();
    cells_.query(x, support_, -1, found_[count_]);
    return ++count_ < kLanes || flush(done);
  }

  template <class Done>
  bool flush(const Done& done) {
    if (count_ == 0) return true;
    const std::int32_t* nodes[kLanes];
    std::size_t sizes[kLanes];
    double* phi[kLanes];
    MlsBasis basis[kLanes];
    for (int l = 0; l < count_; ++l) {
      phi_[l].resize(found_[l].size());
      nodes[l] = found_[l].data();
      sizes[l] = found_[l].size();
      phi[l] = phi_[l].data();
    }
    mls_centres(count_, x_, nodes, sizes, donor_x_, domain_, support_, MlsOptions{}, scratch_, phi, basis);
    bool ok = true;
    for (int l = 0; l < count_; ++l) {
      if (basis[l] == MlsBasis::none) {
        ok = false;
      } else {
        done(tag_[l], found_[l], phi_[l]);
      }
    }
    count_ = 0;
    return ok;
  }

 private:
  static constexpr int kLanes = detail::kMlsLanes;
  const CellList& cells_;
  std::span<const Vec2> donor_x_;
  const Domain& domain_;
  double support_;
  MlpgrScratch scratch_;
  int count_ = 0;
  Vec2 x_[kLanes];
  std::int64_t tag_[kLanes] = {};
  std::vector<std::int32_t> found_[kLanes];
  std::vector<double> phi_[kLanes];
};

}  // namespace

void remesh(State& state, const CaseSpec& spec) {
  const ParticleSet& old = state.particles;
  const std::int64_t n = static_cast<std::int64_t>(old.size());
  std::vector<std::int64_t> fluid;
  for (std::int64_t i = 0; i < n; ++i) {
    if (old.kind[i] != Kind::fluid) continue;
    if (!fluid.empty() && old.phase[i] != old.phase[fluid.front()]) {
      throw InputError("remeshing works with one fluid only; this case has fluid particles of two fluids");
    }
    fluid.push_back(i);
  }
  const std::vector<Vec2> lattice = fluid_lattice(spec);
  if (lattice.size() != fluid.size()) {
    throw InputError("remeshing: the lattice has " + std::to_string(lattice.size()) + " points for " +
                     std::to_string(fluid.size()) + " fluid particles");
  }
  const double support = spec.method.support_radius * spec.spacing;
  // Donors: every non-dummy particle (walls carry the boundary velocity).
  std::vector<Vec2> donor_position;
  std::vector<std::int64_t> donor;
  for (std::int64_t i = 0; i < n; ++i) {
    if (old.kind[i] == Kind::dummy) continue;
    donor.push_back(i);
    donor_position.push_back(old.position[i]);
  }
  CellList cells(spec.domain, support);
  cells.build(donor_position);

  State next = state;
  // The last step's increment p^n - p^{n-1} of the nodal pressures, interpolated like p^n, keeps
  // the extrapolated warm start of the next solve (State::pressure_interpolated).
  const bool keep_previous = !state.nodal_pressure_previous.empty();
  next.pressure_interpolated = keep_previous;
  const bool keep_pa = !state.pressure_acceleration.empty();
  const std::int64_t m = static_cast<std::int64_t>(fluid.size());
  bool failed = false;
#pragma omp parallel
  {
    DonorFits fits(cells, donor_position, spec.domain, support);
    const auto done = [&](std::int64_t k, const std::vector<std::int32_t>& found,
                          const std::vector<double>& phi) {
      Vec2 u = Vec2::Zero(), a = Vec2::Zero(), pa = Vec2::Zero();
      double p = 0.0, pn = 0.0, d = 0.0;
      for (std::size_t q = 0; q < found.size(); ++q) {
        const std::int64_t j = donor[found[q]];
        u += phi[q] * old.velocity[j];
        a += phi[q] * state.acceleration[j];
        if (keep_pa) pa += phi[q] * state.pressure_acceleration[j];
        p += phi[q] * old.pressure[j];
        pn += phi[q] * state.nodal_pressure[j];
        if (keep_previous) d += phi[q] * (state.nodal_pressure[j] - state.nodal_pressure_previous[j]);
      }
      const std::int64_t slot = fluid[k];
      next.particles.position[slot] = lattice[k];
      next.particles.velocity[slot] = u;
      next.particles.pressure[slot] = p;
      next.acceleration[slot] = a;
      if (keep_pa) next.pressure_acceleration[slot] = pa;
      next.nodal_pressure[slot] = pn;
      if (keep_previous) next.nodal_pressure_previous[slot] = pn - d;
    };
    bool ok = true;
#pragma omp for schedule(static)
    for (std::int64_t k = 0; k < m; ++k) ok = fits.add(lattice[k], k, done) && ok;
    ok = fits.flush(done) && ok;
    if (!ok) {
#pragma omp atomic write
      failed = true;
    }
  }
  if (failed) throw NumericalError("remeshing: a lattice point has no particle within the MLS support");
  state = std::move(next);
}

}  // namespace mlpgr

namespace mlpgr {
namespace {

constexpr int kRings = 3;  // as the case builder's conforming circle

// n = rot_cw(t): the chain runs along t = rot_ccw(n), n from phase 0 to phase 1.
Vec2 rot_cw(const Vec2& v) { return {v.y(), -v.x()}; }
Vec2 rot_ccw(const Vec2& v) { return {-v.y(), v.x()}; }

struct CurveFit {
  Vec2 x, d1, d2;  // position and derivatives in arc length
};

// Cumulative chord lengths of a polyline; returns its length (closed: with the closing segment).
double arc_lengths(const std::vector<Vec2>& pts, bool open, std::vector<double>& s) {
  s.assign(pts.size(), 0.0);
  for (std::size_t k = 1; k < pts.size(); ++k) s[k] = s[k - 1] + (pts[k] - pts[k - 1]).norm();
  return open ? s.back() : s.back() + (pts.front() - pts.back()).norm();
}

// Quadratic least-squares fit of x(s) about s0 over |s - s0| < h (quartic weight); s periodic on a
// closed curve.
bool fit_at(const std::vector<Vec2>& pts, const std::vector<double>& s, double length, bool open, double s0,
            double h, CurveFit& out) {
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 3, 2> b = Eigen::Matrix<double, 3, 2>::Zero();
  int count = 0;
  for (std::size_t k = 0; k < pts.size(); ++k) {
    double ds = s[k] - s0;
    if (!open) ds -= length * std::round(ds / length);
    if (std::abs(ds) >= h) continue;
    const double w = quartic_weight(std::abs(ds) / h);
    const double q = ds / h;
    const Eigen::Vector3d p(1.0, q, q * q);
    a += w * p * p.transpose();
    b += w * p * pts[k].transpose();
    ++count;
  }
  if (count < 4) return false;
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(a);
  if (ldlt.info() != Eigen::Success || !(ldlt.rcond() > 1e-10)) return false;
  const Eigen::Matrix<double, 3, 2> c = ldlt.solve(b);
  out.x = c.row(0).transpose();
  out.d1 = c.row(1).transpose() / h;
  out.d2 = 2.0 * c.row(2).transpose() / (h * h);
  return true;
}

// The curve through pts, smoothed and resampled at equal steps of arc length of about `spacing`
// (a closed curve at >= 8 points, an open one from end to end). Widens the fit window where the
// points are too sparse.
bool resample(const std::vector<Vec2>& pts, bool open, double spacing, double window, std::vector<CurveFit>& out) {
  std::vector<double> s;
  const double length = arc_lengths(pts, open, s);
  const auto steps = static_cast<std::size_t>(std::max<long>(open ? 2 : 8, std::lround(length / spacing)));
  out.resize(open ? steps + 1 : steps);
  for (std::size_t i = 0; i < out.size(); ++i) {
    const double s0 = length * static_cast<double>(i) / static_cast<double>(steps);
    bool ok = false;
    for (double h = window; !ok && h <= 2.5 * window; h *= 1.5) ok = fit_at(pts, s, length, open, s0, h, out[i]);
    if (!ok) return false;
  }
  return true;
}

// A walled side of the domain: axis, coordinate, and the sign of the inward normal.
struct Wall {
  int axis = 0;
  double at = 0.0;
  double inward = 1.0;
  [[nodiscard]] double distance(const Vec2& x) const { return inward * (x[axis] - at); }
};

std::vector<Wall> walls_of(const Domain& domain) {
  std::vector<Wall> out;
  for (int a = 0; a < 2; ++a) {
    if (a == 0 ? domain.periodic_x : domain.periodic_y) continue;
    out.push_back({a, domain.min[a], 1.0});
    out.push_back({a, domain.max[a], -1.0});
  }
  return out;
}

// The nearest wall to x and its distance (-1 and infinity without walls).
int nearest_wall(const std::vector<Wall>& walls, const Vec2& x, double& distance) {
  int best = -1;
  distance = std::numeric_limits<double>::infinity();
  for (std::size_t w = 0; w < walls.size(); ++w) {
    const double d = walls[w].distance(x);
    if (d < distance) {
      distance = d;
      best = static_cast<int>(w);
    }
  }
  return best;
}

// Trims the end of an open polyline (front or back) that lies beyond `wall` and continues it along
// its end tangent to the wall line, at steps of at most `step`. The normals (if any) are continued
// with the end's normal. False when the end does not head towards the wall (within 73 degrees of
// its normal) or the polyline gets too short.
bool end_on_wall(std::vector<Vec2>& pts, std::vector<Vec2>* nrm, bool front, const Wall& wall, double step) {
  if (!front) {
    std::reverse(pts.begin(), pts.end());
    if (nrm != nullptr) std::reverse(nrm->begin(), nrm->end());
  }
  std::size_t cut = 0;
  while (cut + 2 < pts.size() && wall.distance(pts[cut]) <= 0.0) ++cut;
  pts.erase(pts.begin(), pts.begin() + static_cast<std::ptrdiff_t>(cut));
  if (nrm != nullptr) nrm->erase(nrm->begin(), nrm->begin() + static_cast<std::ptrdiff_t>(cut));
  bool ok = pts.size() >= 2 && wall.distance(pts[0]) > 0.0;
  if (ok) {
    const Vec2 dir = (pts[0] - pts[1]).normalized();
    const double towards = -wall.inward * dir[wall.axis];
    ok = towards > 0.3;
    if (ok) {
      const double length = wall.distance(pts[0]) / towards;
      const auto m = static_cast<long>(std::ceil(length / step));
      std::vector<Vec2> head, head_n;
      for (long k = m; k >= 1; --k) {
        Vec2 x = pts[0] + dir * (length * static_cast<double>(k) / static_cast<double>(m));
        x[wall.axis] = k == m ? wall.at : x[wall.axis];
        head.push_back(x);
        if (nrm != nullptr) head_n.push_back(nrm->front());
      }
      pts.insert(pts.begin(), head.begin(), head.end());
      if (nrm != nullptr) nrm->insert(nrm->begin(), head_n.begin(), head_n.end());
    }
  }
  if (!front) {
    std::reverse(pts.begin(), pts.end());
    if (nrm != nullptr) std::reverse(nrm->begin(), nrm->end());
  }
  return ok;
}

// Points at equal steps of about dx along a polyline: a closed one staggered by `stagger` steps, an
// open one (from wall to wall) without its two ends.
void ring_points(const std::vector<Vec2>& pts, bool open, double dx, double stagger, std::vector<Vec2>& out) {
  std::vector<double> s;
  const double length = arc_lengths(pts, open, s);
  const long count = std::max<long>(open ? 2 : 3, std::lround(length / dx));
  std::size_t seg = 0;
  const std::size_t m = pts.size();
  for (long i = open ? 1 : 0; i < count; ++i) {
    const double target = length * (static_cast<double>(i) + (open ? 0.0 : stagger)) / static_cast<double>(count);
    while (seg + 1 < m && s[seg + 1] <= target) ++seg;
    const Vec2& a = pts[seg];
    const Vec2& b = pts[(seg + 1) % m];
    const double len = (seg + 1 < m ? s[seg + 1] : length) - s[seg];
    const double f = len > 0.0 ? std::min(1.0, (target - s[seg]) / len) : 0.0;
    out.push_back(a + f * (b - a));
  }
}

struct Curve {
  bool open = false;
  std::vector<Vec2> fine;     // smoothed curve at spacing ~dx / 4 (unwrapped coordinates)
  std::vector<Vec2> normal;   // unit normal at each fine point, towards phase 1
  std::vector<Vec2> polygon;  // closed: fine; open: fine closed along the domain's boundary
  Vec2 poly_lo, poly_hi;      // bounding box of `polygon`
  std::vector<int> end_wall;  // open: the walls at the front and the back
  Vec2 lo, hi;                // bounding box of `fine`
  int inside_phase = 0;       // the phase enclosed by `polygon`
  // The fine points binned in square cells of side `cell` from grid_lo (grid_nx x grid_ny cells,
  // points of cell c at cell_points[cell_start[c] .. cell_start[c + 1])), for nearest_squared.
  Vec2 grid_lo;
  double cell = 0.0;
  long grid_nx = 0, grid_ny = 0;
  std::vector<std::int32_t> cell_start, cell_points;
  // The polygon's edges (edge i from polygon[i] to polygon[i - 1], cyclically) in horizontal strips of
  // height `strip` from poly_lo.y(), each edge in every strip its closed range of y meets, for
  // inside_curve.
  double strip = 0.0;
  long strips = 0;
  std::vector<std::int32_t> strip_start, strip_edges;
};

// Counting sort of the items 0 .. count - 1 into `bins` bins, bin_of(item, add) calling add(bin)
// for each bin of the item: start (bins + 1 entries) and items, items in increasing order per bin.
template <class BinOf>
void bin_items(std::size_t count, long bins, const BinOf& bin_of, std::vector<std::int32_t>& start,
               std::vector<std::int32_t>& items) {
  start.assign(static_cast<std::size_t>(bins) + 1, 0);
  for (std::size_t k = 0; k < count; ++k)
    bin_of(k, [&](long b) { ++start[static_cast<std::size_t>(b) + 1]; });
  for (long b = 0; b < bins; ++b)
    start[static_cast<std::size_t>(b) + 1] += start[static_cast<std::size_t>(b)];
  items.resize(static_cast<std::size_t>(start.back()));
  std::vector<std::int32_t> at(start.begin(), start.end() - 1);
  for (std::size_t k = 0; k < count; ++k) {
    bin_of(k, [&](long b) {
      items[static_cast<std::size_t>(at[static_cast<std::size_t>(b)]++)] = static_cast<std::int32_t>(k);
    });
  }
}

// The bin of coordinate v in bins of width w from v0, clamped to [0, n): monotone in v.
long bin_of_coordinate(double v, double v0, double w, long n) {
  return std::clamp(static_cast<long>(std::floor((v - v0) / w)), 0L, n - 1);
}

// The indexes of a curve (Curve::cell_start and on), after its bounding boxes: the grid covers the
// box of `fine` widened by `margin` on every side (where classify asks for the nearest point).
void index_curve(Curve& cv, double margin, double cell) {
  cv.cell = cell;
  cv.grid_lo = cv.lo - Vec2::Constant(margin);
  const Vec2 extent = cv.hi - cv.lo + Vec2::Constant(2.0 * margin);
  cv.grid_nx = std::max(1L, static_cast<long>(std::ceil(extent.x() / cell)));
  cv.grid_ny = std::max(1L, static_cast<long>(std::ceil(extent.y() / cell)));
  bin_items(
      cv.fine.size(), cv.grid_nx * cv.grid_ny,
      [&](std::size_t k, const auto& add) {
        const Vec2& f = cv.fine[k];
        add(bin_of_coordinate(f.y(), cv.grid_lo.y(), cell, cv.grid_ny) * cv.grid_nx +
            bin_of_coordinate(f.x(), cv.grid_lo.x(), cell, cv.grid_nx));
      },
      cv.cell_start, cv.cell_points);
  const std::size_t m = cv.polygon.size();
  cv.strips = std::clamp(static_cast<long>(m / 2), 1L, 4096L);
  cv.strip = std::max(cv.poly_hi.y() - cv.poly_lo.y(), 1e-300) / static_cast<double>(cv.strips);
  bin_items(
      m, cv.strips,
      [&](std::size_t i, const auto& add) {
        const double ya = cv.polygon[i].y(), yb = cv.polygon[i == 0 ? m - 1 : i - 1].y();
        const long from = bin_of_coordinate(std::min(ya, yb), cv.poly_lo.y(), cv.strip, cv.strips);
        const long to = bin_of_coordinate(std::max(ya, yb), cv.poly_lo.y(), cv.strip, cv.strips);
        for (long b = from; b <= to; ++b) add(b);
      },
      cv.strip_start, cv.strip_edges);
}

// min over the fine points f of (f - x).squaredNorm(), for x in the grid's box: exactly the minimum
// of the loop over all of them (the same values; a minimum does not depend on the order), from the
// cells in square rings around x's cell, outwards until every point not yet seen is farther than
// the nearest one seen (a point r or more rings out is at least (r - 1) cells away).
double nearest_squared(const Curve& cv, const Vec2& x) {
  const long ci = bin_of_coordinate(x.x(), cv.grid_lo.x(), cv.cell, cv.grid_nx);
  const long cj = bin_of_coordinate(x.y(), cv.grid_lo.y(), cv.cell, cv.grid_ny);
  double best = std::numeric_limits<double>::infinity();
  const long rings = std::max(cv.grid_nx, cv.grid_ny);
  for (long r = 0; r <= rings; ++r) {
    for (long j = std::max(cj - r, 0L); j <= std::min(cj + r, cv.grid_ny - 1); ++j) {
      const bool edge_row = j == cj - r || j == cj + r;
      for (long i = ci - r; i <= ci + r; i += edge_row || r == 0 ? 1 : 2 * r) {
        if (i < 0 || i >= cv.grid_nx) continue;
        const std::size_t c = static_cast<std::size_t>(j * cv.grid_nx + i);
        for (std::int32_t k = cv.cell_start[c]; k < cv.cell_start[c + 1]; ++k) {
          best = std::min(best,
                          (cv.fine[static_cast<std::size_t>(cv.cell_points[static_cast<std::size_t>(k)])] - x)
                              .squaredNorm());
        }
      }
    }
    // Rings beyond r: at least r cells from x's cell, so r cells from x (less a margin for rounding).
    const double reach = (static_cast<double>(r) - 1e-3) * cv.cell;
    if (r > 0 && best < reach * reach) break;
  }
  return best;
}

// Bounding box [lo, hi] of a non-empty set of points.
void bounding_box(const std::vector<Vec2>& pts, Vec2& lo, Vec2& hi) {
  lo = hi = pts.front();
  for (const Vec2& x : pts) {
    lo = lo.cwiseMin(x);
    hi = hi.cwiseMax(x);
  }
}

// Crossing-number test of x against cv.polygon. Outside the polygon's range of y no edge can toggle
// (its ends are both above or both below x), and to the right of its range of x no crossing lies
// right of x (a margin of 1e-9 covers the rounding of the crossing): there the answer is false
// without the edges. Otherwise only the edges of x's strip are tested: an edge crosses the line of
// x only if x.y() lies in its range of y, so the edges left out would not toggle.
bool inside_curve(const Curve& cv, const Vec2& x) {
  if (!(x.y() >= cv.poly_lo.y() && x.y() < cv.poly_hi.y())) return false;
  if (x.x() > cv.poly_hi.x() + 1e-9 * (1.0 + std::abs(cv.poly_hi.x()))) return false;
  const std::size_t m = cv.polygon.size();
  const auto b = static_cast<std::size_t>(bin_of_coordinate(x.y(), cv.poly_lo.y(), cv.strip, cv.strips));
  bool in = false;
  for (std::int32_t k = cv.strip_start[b]; k < cv.strip_start[b + 1]; ++k) {
    const auto i = static_cast<std::size_t>(cv.strip_edges[static_cast<std::size_t>(k)]);
    const Vec2& a = cv.polygon[i];
    const Vec2& e = cv.polygon[i == 0 ? m - 1 : i - 1];
    if ((a.y() > x.y()) != (e.y() > x.y()) &&
        x.x() < (e.x() - a.x()) * (x.y() - a.y()) / (e.y() - a.y()) + a.x()) {
      in = !in;
    }
  }
  return in;
}

// Position along the boundary of the box [min, max], counter-clockwise from min.
double perimeter_position(const Domain& domain, const Vec2& x) {
  const Vec2 l = domain.length();
  const Vec2 d = x - domain.min;
  const double to[4] = {std::abs(d.y()), std::abs(l.x() - d.x()), std::abs(l.y() - d.y()), std::abs(d.x())};
  const int side = static_cast<int>(std::min_element(to, to + 4) - to);
  switch (side) {
    case 0: return d.x();
    case 1: return l.x() + d.y();
    case 2: return l.x() + l.y() + (l.x() - d.x());
    default: return 2.0 * l.x() + l.y() + (l.y() - d.y());
  }
}

std::string point_text(const Vec2& x) {
  std::ostringstream o;
  o << "(" << x.x() << ", " << x.y() << ")";
  return o.str();
}

}  // namespace

InterfaceRemeshReport remesh_interface(State& state, const CaseSpec& spec, const ParticleSet& flagged,
                                       const std::vector<Vec2>& normal, int layer_phase) {
  InterfaceRemeshReport rep;
  const ParticleSet& old = state.particles;
  const Domain& domain = spec.domain;
  const double dx = spec.spacing;
  const std::int64_t n = static_cast<std::int64_t>(old.size());
  const auto skip = [&](std::string why) {
    rep.skipped = std::move(why);
    return rep;
  };
  const std::vector<Wall> walls = walls_of(domain);
  const bool boxed = walls.size() == 4;  // open curves are closed along the box's sides

  // 1. Chains of interface particles: first the open ones, from an interface particle next to a
  //    wall whose tangent leads away from it, then the closed ones.
  std::vector<std::int64_t> iface;
  for (std::int64_t i = 0; i < n; ++i) {
    if (flagged.kind[i] == Kind::fluid && flagged.is_interface(i) && normal[i].squaredNorm() > 0.0) iface.push_back(i);
  }
  const std::size_t m = iface.size();
  std::vector<std::uint8_t> used(m, 0);
  struct Chain {
    std::vector<Vec2> pts, nrm;
    bool open = false;
  };
  std::vector<Chain> chains;
  const double reach = 4.0 * dx;
  const double near_wall = 3.0 * dx;
  const auto wall_start = [&]() {
    std::size_t best = m;
    double best_d = std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < m; ++j) {
      if (used[j] != 0) continue;
      const Vec2& x = flagged.position[iface[j]];
      double d = 0.0;
      const int w = nearest_wall(walls, x, d);
      if (w < 0 || d > near_wall) continue;
      const Vec2 t = rot_ccw(normal[iface[j]]);
      if (walls[w].inward * t[walls[w].axis] <= 0.0) continue;
      if (d < best_d) {
        best_d = d;
        best = j;
      }
    }
    return best;
  };
  for (int pass = 0; pass < 2; ++pass) {
    for (;;) {
      std::size_t start = m;
      if (pass == 0) {
        start = wall_start();
      } else {
        for (std::size_t j = 0; j < m && start == m; ++j) {
          if (used[j] == 0) start = j;
        }
      }
      if (start == m) break;
      Chain chain;
      chain.open = pass == 0;
      chain.pts.push_back(flagged.position[iface[start]]);
      chain.nrm.push_back(normal[iface[start]]);
      used[start] = 1;
      std::size_t cur = start;
      bool ended = false, fragment = false;
      for (std::size_t guard = 0; guard <= m && !ended && !fragment; ++guard) {
        const Vec2& xc = flagged.position[iface[cur]];
        const Vec2& nc = normal[iface[cur]];
        // Ahead: along the tangent of the particle's normal and the direction the chain came from
        // (the fitted normal of a particle at a corner can be off by tens of degrees).
        Vec2 t = rot_ccw(nc);
        if (chain.pts.size() >= 2) {
          const Vec2 came = chain.pts.back() - chain.pts[chain.pts.size() - 2];
          if (came.norm() > 0.0) t = (t + came.normalized()).normalized();
        }
        std::size_t best = m;
        double best_r = std::numeric_limits<double>::infinity();
        for (std::size_t j = 0; j < m; ++j) {
          if (used[j] != 0 && !(!chain.open && j == start && chain.pts.size() >= 4)) continue;
          const Vec2 d = domain.delta(xc, flagged.position[iface[j]]);
          const double r = d.norm();
          if (!(r > 0.0) || r > reach || d.dot(t) <= 0.2 * r || normal[iface[j]].dot(nc) <= -0.5) continue;
          if (r < best_r) {
            best_r = r;
            best = j;
          }
        }
        if (best == m) {
          double d = 0.0;
          nearest_wall(walls, xc, d);
          if (chain.open && d <= near_wall && chain.pts.size() >= 8) {
            // A closed curve near a wall (a bubble beside it) is found from the wall too; its end
            // comes back to its start.
            if ((chain.pts.back() - chain.pts.front()).norm() < reach) chain.open = false;
            ended = true;
            break;
          }
          if (d <= near_wall && chain.pts.size() < 8) {
            fragment = true;  // a few interface particles left at a contact line
            break;
          }
          return skip("an interface curve does not close (it stops at " + point_text(xc) + ")");
        }
        const Vec2 next = chain.pts.back() + domain.delta(xc, flagged.position[iface[best]]);
        if (best == start) {
          if ((next - chain.pts.front()).norm() > dx) return skip("an interface curve wraps around a periodic axis");
          ended = true;
        } else {
          used[best] = 1;
          chain.pts.push_back(next);
          chain.nrm.push_back(normal[iface[best]]);
          cur = best;
        }
      }
      if (fragment) continue;  // its particles stay marked as used
      if (!ended) return skip("an interface curve does not close");
      if (chain.pts.size() < 8) return skip("an interface curve has fewer than 8 particles");
      if (chain.open && !boxed) return skip("an interface meets a wall in a periodic domain");
      // Interface particles beside the chain (bunched ones it stepped over) belong to it.
      for (std::size_t j = 0; j < m; ++j) {
        if (used[j] != 0) continue;
        for (const Vec2& x : chain.pts) {
          if (domain.delta(x, flagged.position[iface[j]]).norm() < 2.0 * dx) {
            used[j] = 1;
            break;
          }
        }
      }
      chains.push_back(std::move(chain));
    }
  }
  if (chains.empty()) return skip("no interface particles");
  rep.curves = static_cast<int>(chains.size());

  // 2. Smoothed curves (open ones continued to their walls).
  const double band = (kRings + 0.5) * dx;
  const Vec2 length = domain.length();
  std::vector<Curve> curves(chains.size());
  std::vector<Vec2> new_x;
  std::vector<std::uint8_t> new_phase;
  std::vector<std::uint8_t> new_layer;
  for (std::size_t c = 0; c < chains.size(); ++c) {
    const bool open = chains[c].open;
    Curve& cv = curves[c];
    cv.open = open;
    std::vector<CurveFit> coarse, fine;
    if (!resample(chains[c].pts, open, dx, 3.0 * dx, coarse)) return skip("an interface curve could not be fitted");
    std::vector<Vec2> q(coarse.size());
    for (std::size_t k = 0; k < coarse.size(); ++k) q[k] = coarse[k].x;
    if (!resample(q, open, 0.25 * dx, 3.0 * dx, fine)) return skip("an interface curve could not be fitted");
    cv.fine.resize(fine.size());
    cv.normal.resize(fine.size());
    for (std::size_t k = 0; k < fine.size(); ++k) {
      const double speed = fine[k].d1.norm();
      if (!(speed > 0.0)) return skip("an interface curve could not be fitted");
      const Vec2 t = fine[k].d1 / speed;
      cv.fine[k] = fine[k].x;
      cv.normal[k] = rot_cw(t);
    }
    double orientation = 0.0;
    for (std::size_t k = 0; k < chains[c].pts.size(); ++k) {
      std::size_t near = 0;
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t f = 0; f < cv.fine.size(); ++f) {
        const double d2 = (cv.fine[f] - chains[c].pts[k]).squaredNorm();
        if (d2 < best) {
          best = d2;
          near = f;
        }
      }
      orientation += cv.normal[near].dot(chains[c].nrm[k]);
    }
    if (!(orientation > 0.0)) return skip("an interface curve's normals disagree with the particles'");
    if (open) {
      // Continued along the end tangents to the walls the chain started and ended at.
      double d = 0.0;
      const int w0 = nearest_wall(walls, cv.fine.front(), d);
      const int w1 = nearest_wall(walls, cv.fine.back(), d);
      if (!end_on_wall(cv.fine, &cv.normal, true, walls[w0], 0.25 * dx) ||
          !end_on_wall(cv.fine, &cv.normal, false, walls[w1], 0.25 * dx)) {
        return skip("an interface meets a wall at a grazing angle");
      }
      cv.end_wall = {w0, w1};
    }
    bounding_box(cv.fine, cv.lo, cv.hi);
    for (int a = 0; a < 2; ++a) {
      const bool periodic = a == 0 ? domain.periodic_x : domain.periodic_y;
      if (periodic && cv.hi[a] - cv.lo[a] + 2.0 * band > 0.5 * length[a]) {
        return skip("an interface curve spans half a period");
      }
    }
    cv.polygon = cv.fine;
    if (open) {
      // Closed along the box's sides, counter-clockwise from the back end to the front end.
      const double perimeter = 2.0 * (length.x() + length.y());
      const double from = perimeter_position(domain, cv.fine.back());
      double to = perimeter_position(domain, cv.fine.front());
      if (to <= from) to += perimeter;
      const double corner_at[4] = {length.x(), length.x() + length.y(), 2.0 * length.x() + length.y(), perimeter};
      const Vec2 corner[4] = {Vec2(domain.max.x(), domain.min.y()), domain.max, Vec2(domain.min.x(), domain.max.y()),
                              domain.min};
      for (int lap = 0; lap < 2; ++lap) {
        for (int k = 0; k < 4; ++k) {
          const double at = corner_at[k] + lap * perimeter;
          if (at > from && at < to) cv.polygon.push_back(corner[k]);
        }
      }
    }
    bounding_box(cv.polygon, cv.poly_lo, cv.poly_hi);
    index_curve(cv, band, dx);
    const Vec2 probe = cv.fine[cv.fine.size() / 2] + dx * cv.normal[cv.fine.size() / 2];
    cv.inside_phase = inside_curve(cv, probe) ? 1 : 0;
  }
  // Distance to the nearest curve and the phase of that side.
  const auto classify = [&](const Vec2& x, double& dist) {
    dist = std::numeric_limits<double>::infinity();
    int phase = -1;
    for (const Curve& cv : curves) {
      const Vec2 xl = cv.fine.front() + domain.delta(cv.fine.front(), x);
      double d = std::numeric_limits<double>::infinity();
      if ((xl.array() >= (cv.lo.array() - band)).all() && (xl.array() <= (cv.hi.array() + band)).all()) {
        d = std::sqrt(nearest_squared(cv, xl));
      } else {
        d = ((cv.lo - xl).cwiseMax(xl - cv.hi)).cwiseMax(0.0).norm();
      }
      if (d < dist) {
        dist = d;
        phase = inside_curve(cv, xl) ? cv.inside_phase : 1 - cv.inside_phase;
      }
    }
    return phase;
  };
  // classify is read-only, so the points are classified in parallel and then used in order, as one
  // thread would: the distances to the curves took 3.2 of the 11.7 ms of a remeshing of the bubble
  // at dx = 1/80 on one thread (the interpolation below, parallel already, 7.2).
  const auto classify_all = [&](const std::vector<Vec2>& xs, std::vector<int>& phase, std::vector<double>& dist) {
    const std::int64_t m = static_cast<std::int64_t>(xs.size());
    phase.resize(xs.size());
    dist.resize(xs.size());
#pragma omp parallel for schedule(dynamic, 64) if (m > 256)
    for (std::int64_t k = 0; k < m; ++k) phase[k] = classify(xs[k], dist[k]);
  };
  std::vector<int> class_phase;
  std::vector<double> class_dist;
  {
    std::vector<Vec2> fluid_x;
    std::vector<std::int64_t> fluid_i;
    for (std::int64_t i = 0; i < n; ++i) {
      if (old.kind[i] != Kind::fluid) continue;
      fluid_x.push_back(old.position[i]);
      fluid_i.push_back(i);
    }
    classify_all(fluid_x, class_phase, class_dist);
    for (std::size_t k = 0; k < fluid_i.size(); ++k) {
      const std::int64_t i = fluid_i[k];
      if (class_dist[k] > band + 1.5 * dx && class_phase[k] != old.phase[i]) {
        return skip("the fluid-" + std::to_string(old.phase[i]) + " particle at " + point_text(old.position[i]) +
                    " lies on the other side of the interface curves (an interface that was not chained)");
      }
    }
  }
  // 3. The layout: candidates in order of priority (the interface rows, then the rings outwards,
  //    then the lattice), each kept only where it fits. Accepted points are binned in cells of dx.
  const Vec2 grid_lo = domain.min - Vec2::Constant(dx);
  const auto grid_n = (length / dx).array().ceil().cast<long>() + 3;
  std::vector<std::vector<std::int32_t>> grid(static_cast<std::size_t>(grid_n.x() * grid_n.y()));
  const auto cell_of = [&](const Vec2& x) {
    const Vec2 w = domain.wrap(x);
    const long i = std::clamp(static_cast<long>((w.x() - grid_lo.x()) / dx), 0L, grid_n.x() - 1);
    const long j = std::clamp(static_cast<long>((w.y() - grid_lo.y()) / dx), 0L, grid_n.y() - 1);
    return std::pair<long, long>{i, j};
  };
  // Distance from x to the nearest accepted point, up to `radius` (<= dx; infinity beyond).
  const auto nearest_accepted = [&](const Vec2& x, double radius) {
    const auto [ci, cj] = cell_of(x);
    double best = std::numeric_limits<double>::infinity();
    for (long j = cj - 1; j <= cj + 1; ++j) {
      for (long i = ci - 1; i <= ci + 1; ++i) {
        long ii = i, jj = j;
        if (domain.periodic_x) ii = (ii % grid_n.x() + grid_n.x()) % grid_n.x();
        if (domain.periodic_y) jj = (jj % grid_n.y() + grid_n.y()) % grid_n.y();
        if (ii < 0 || jj < 0 || ii >= grid_n.x() || jj >= grid_n.y()) continue;
        for (std::int32_t k : grid[static_cast<std::size_t>(jj * grid_n.x() + ii)]) {
          const double d = domain.delta(x, new_x[static_cast<std::size_t>(k)]).norm();
          if (d < radius) best = std::min(best, d);
        }
      }
    }
    return best;
  };
  const auto accept = [&](const Vec2& x, int phase, bool layer) {
    const auto [i, j] = cell_of(x);
    grid[static_cast<std::size_t>(j * grid_n.x() + i)].push_back(static_cast<std::int32_t>(new_x.size()));
    new_x.push_back(domain.wrap(x));
    new_phase.push_back(static_cast<std::uint8_t>(phase));
    new_layer.push_back(layer ? 1 : 0);
  };
  // A ring point is kept when it is as far from every curve as its ring is (where an offset folds
  // over, towards a centre of curvature tighter than the ring, it comes nearer to another part
  // of the curve), lies on its ring's side, is at least 0.75 dx from walls and 0.55 dx from the
  // points kept before it.
  for (int level = 0; level <= kRings; ++level) {
    for (const Curve& cv : curves) {
      for (int side = 0; side < (level == 0 ? 1 : 2); ++side) {  // the curve itself once
        const int ring = side == 0 ? -level : level;
        const int phase = ring < 0 ? 0 : (ring > 0 ? 1 : layer_phase);
        std::vector<Vec2> offset(cv.fine.size());
        for (std::size_t k = 0; k < offset.size(); ++k) offset[k] = cv.fine[k] + ring * dx * cv.normal[k];
        if (cv.open && ring != 0 &&
            (!end_on_wall(offset, nullptr, true, walls[cv.end_wall[0]], 0.25 * dx) ||
             !end_on_wall(offset, nullptr, false, walls[cv.end_wall[1]], 0.25 * dx))) {
          continue;  // the offset meets its wall at a grazing angle: no ring
        }
        std::vector<Vec2> pts;
        ring_points(offset, cv.open, dx, (ring & 1) != 0 ? 0.5 : 0.0, pts);
        if (ring != 0) classify_all(pts, class_phase, class_dist);
        for (std::size_t k = 0; k < pts.size(); ++k) {
          const Vec2& x = pts[k];
          double wall_d = 0.0;
          nearest_wall(walls, x, wall_d);
          if (wall_d < 0.75 * dx) continue;
          if (ring != 0 && (class_phase[k] != phase || class_dist[k] < (std::abs(ring) - 0.4) * dx)) continue;
          if (nearest_accepted(x, 0.55 * dx) < 0.55 * dx) continue;
          accept(x, phase, ring == 0);
        }
      }
    }
  }
  // The lattice beyond the band, and within it where the rings left a hole (no point within
  // 0.8 dx; inside intact rings every point is within 0.71 dx of one).
  const std::vector<Vec2> lattice = fluid_lattice(spec);
  classify_all(lattice, class_phase, class_dist);
  for (std::size_t k = 0; k < lattice.size(); ++k) {
    const double dist = class_dist[k];
    if (dist < band && (dist < dx || nearest_accepted(lattice[k], 0.8 * dx) < 0.8 * dx)) continue;
    accept(lattice[k], class_phase[k], false);
  }

  // 4. Interpolation, per phase, from that phase's particles, the interface particles and walls.
  const double support = spec.method.support_radius * dx;
  std::vector<std::int64_t> donor[2];
  std::vector<Vec2> donor_x[2];
  for (std::int64_t j = 0; j < n; ++j) {
    for (int a = 0; a < 2; ++a) {
      const bool fluid = old.kind[j] == Kind::fluid && (old.phase[j] == a || old.is_interface(j));
      const bool wall = old.kind[j] == Kind::wall && old.phase[j] == a;
      if (!fluid && !wall) continue;
      donor[a].push_back(j);
      donor_x[a].push_back(old.position[j]);
    }
  }
  std::vector<CellList> cells;
  for (int a = 0; a < 2; ++a) {
    cells.emplace_back(domain, support);
    cells.back().build(donor_x[a]);
  }
  const std::int64_t nf = static_cast<std::int64_t>(new_x.size());
  std::vector<Vec2> u(nf), acc(nf);
  const bool keep_pa = !state.pressure_acceleration.empty();
  std::vector<Vec2> pacc(keep_pa ? nf : 0);
  std::vector<double> p(nf), pn(nf), po(nf, 0.0), pno(nf, 0.0);
  // The last step's increment of the nodal pressures, d = p^n - p^{n-1}, interpolated like p^n, so
  // that the first solve after the remeshing still starts from the extrapolation p^n + d. Only the
  // own phase has a previous value; an other-phase donor lends its own increment (the jump between
  // its two pressures changes little in a step).
  const bool keep_previous = !state.nodal_pressure_previous.empty();
  std::vector<double> dn(keep_previous ? nf : 0);
  const auto increment = [&](std::int64_t j) { return state.nodal_pressure[j] - state.nodal_pressure_previous[j]; };
  bool failed = false;
  // The points of each phase in lanes (DonorFits): tag 2 k is new particle k in its own phase a,
  // tag 2 k + 1 an interface-layer particle k in the other phase b, whose pressures it carries too.
#pragma omp parallel
  {
    DonorFits fits[2] = {DonorFits(cells[0], donor_x[0], domain, support),
                         DonorFits(cells[1], donor_x[1], domain, support)};
    const auto own = [&](std::int64_t j, int a) { return old.phase[j] == a; };
    const auto done = [&](std::int64_t tag, const std::vector<std::int32_t>& found,
                          const std::vector<double>& phi) {
      const std::int64_t k = tag / 2;
      const int a = (tag & 1) == 0 ? new_phase[k] : 1 - new_phase[k];
      if ((tag & 1) != 0) {
        double pok = 0.0, pnok = 0.0;
        for (std::size_t q = 0; q < found.size(); ++q) {
          const std::int64_t j = donor[a][found[q]];
          pok += phi[q] * (own(j, a) ? old.pressure[j] : old.pressure_other[j]);
          pnok += phi[q] * (own(j, a) ? state.nodal_pressure[j] : state.nodal_pressure_other[j]);
        }
        po[k] = pok;
        pno[k] = pnok;
        return;
      }
      Vec2 uk = Vec2::Zero(), ak = Vec2::Zero(), pak = Vec2::Zero();
      double pk = 0.0, pnk = 0.0, dk = 0.0;
      for (std::size_t q = 0; q < found.size(); ++q) {
        const std::int64_t j = donor[a][found[q]];
        uk += phi[q] * old.velocity[j];
        ak += phi[q] * state.acceleration[j];
        if (keep_pa) pak += phi[q] * state.pressure_acceleration[j];
        pk += phi[q] * (own(j, a) ? old.pressure[j] : old.pressure_other[j]);
        pnk += phi[q] * (own(j, a) ? state.nodal_pressure[j] : state.nodal_pressure_other[j]);
        if (keep_previous) dk += phi[q] * increment(j);
      }
      u[k] = uk;
      acc[k] = ak;
      if (keep_pa) pacc[k] = pak;
      p[k] = pk;
      pn[k] = pnk;
      if (keep_previous) dn[k] = dk;
    };
    bool ok = true;
#pragma omp for schedule(static)
    for (std::int64_t k = 0; k < nf; ++k) {
      const int a = new_phase[k];
      ok = fits[a].add(new_x[k], 2 * k, done) && ok;
      if (new_layer[k] != 0) ok = fits[1 - a].add(new_x[k], 2 * k + 1, done) && ok;
    }
    for (DonorFits& f : fits) ok = f.flush(done) && ok;
    if (!ok) {
#pragma omp atomic write
      failed = true;
    }
  }
  if (failed) return skip("a new particle has no particle of its phase within the MLS support");

  // 5. The new state: new fluid particles, then the walls and dummies as they were.
  State next;
  next.time = state.time;
  next.step = state.step;
  next.dt = state.dt;
  ParticleSet& np = next.particles;
  std::int64_t id = old.next_id();
  for (std::int64_t k = 0; k < nf; ++k) {
    np.id.push_back(id++);
    np.position.push_back(new_x[k]);
    np.velocity.push_back(u[k]);
    np.pressure.push_back(p[k]);
    np.pressure_other.push_back(po[k]);
    np.phase.push_back(new_phase[k]);
    np.kind.push_back(Kind::fluid);
    np.flags.push_back(new_layer[k] != 0 ? flag::interface : 0);
    next.acceleration.push_back(acc[k]);
    if (keep_pa) next.pressure_acceleration.push_back(pacc[k]);
    next.nodal_pressure.push_back(pn[k]);
    next.nodal_pressure_other.push_back(pno[k]);
    if (keep_previous) next.nodal_pressure_previous.push_back(pn[k] - dn[k]);
  }
  for (std::int64_t j = 0; j < n; ++j) {
    if (old.kind[j] == Kind::fluid) {
      ++rep.fluid_before;
      continue;
    }
    np.id.push_back(old.id[j]);
    np.position.push_back(old.position[j]);
    np.velocity.push_back(old.velocity[j]);
    np.pressure.push_back(old.pressure[j]);
    np.pressure_other.push_back(old.pressure_other[j]);
    np.phase.push_back(old.phase[j]);
    np.kind.push_back(old.kind[j]);
    np.flags.push_back(old.flags[j]);
    next.acceleration.push_back(state.acceleration[j]);
    if (keep_pa) next.pressure_acceleration.push_back(state.pressure_acceleration[j]);
    next.nodal_pressure.push_back(state.nodal_pressure[j]);
    next.nodal_pressure_other.push_back(state.nodal_pressure_other[j]);
    if (keep_previous) next.nodal_pressure_previous.push_back(state.nodal_pressure_previous[j]);
  }
  next.pressure_interpolated = keep_previous;
  next.check_consistent();
  rep.fluid_after = nf;
  rep.done = true;
  state = std::move(next);
  return rep;
}

}  // namespace mlpgr
