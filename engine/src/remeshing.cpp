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

namespace mlpgr {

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
  const std::int64_t m = static_cast<std::int64_t>(fluid.size());
  bool failed = false;
#pragma omp parallel
  {
    std::vector<std::int32_t> found;
    std::vector<Vec2> offsets;
    std::vector<double> phi;
#pragma omp for schedule(static)
    for (std::int64_t k = 0; k < m; ++k) {
      const Vec2& x = lattice[k];
      found.clear();
      cells.query(x, support, -1, found);
      offsets.resize(found.size());
      for (std::size_t q = 0; q < found.size(); ++q) offsets[q] = spec.domain.delta(x, donor_position[found[q]]);
      phi.resize(found.size());
      const MlsReport rep = mls_shape(offsets, support, MlsOptions{}, phi);
      if (rep.basis == MlsBasis::none) {
#pragma omp atomic write
        failed = true;
        continue;
      }
      Vec2 u = Vec2::Zero(), a = Vec2::Zero();
      double p = 0.0, pn = 0.0;
      for (std::size_t q = 0; q < found.size(); ++q) {
        const std::int64_t j = donor[found[q]];
        u += phi[q] * old.velocity[j];
        a += phi[q] * state.acceleration[j];
        p += phi[q] * old.pressure[j];
        pn += phi[q] * state.nodal_pressure[j];
      }
      const std::int64_t slot = fluid[k];
      next.particles.position[slot] = x;
      next.particles.velocity[slot] = u;
      next.particles.pressure[slot] = p;
      next.acceleration[slot] = a;
      next.nodal_pressure[slot] = pn;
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

// Cumulative chord lengths of a closed polyline; returns its length.
double arc_lengths(const std::vector<Vec2>& pts, std::vector<double>& s) {
  s.assign(pts.size(), 0.0);
  for (std::size_t k = 1; k < pts.size(); ++k) s[k] = s[k - 1] + (pts[k] - pts[k - 1]).norm();
  return s.back() + (pts.front() - pts.back()).norm();
}

// Quadratic least-squares fit of x(s) about s0 over |s - s0| < h (quartic weight), s periodic.
bool fit_at(const std::vector<Vec2>& pts, const std::vector<double>& s, double length, double s0, double h,
            CurveFit& out) {
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 3, 2> b = Eigen::Matrix<double, 3, 2>::Zero();
  int count = 0;
  for (std::size_t k = 0; k < pts.size(); ++k) {
    double ds = s[k] - s0;
    ds -= length * std::round(ds / length);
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

// The closed curve through pts, smoothed and resampled at `count` points of equal arc length (at
// least 8; 0: length / spacing). Widens the fit window where the points are too sparse.
bool resample(const std::vector<Vec2>& pts, double spacing, double window, std::vector<CurveFit>& out) {
  std::vector<double> s;
  const double length = arc_lengths(pts, s);
  const auto count = static_cast<std::size_t>(std::max<long>(8, std::lround(length / spacing)));
  out.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    const double s0 = length * static_cast<double>(i) / static_cast<double>(count);
    bool ok = false;
    for (double h = window; !ok && h <= 2.5 * window; h *= 1.5) ok = fit_at(pts, s, length, s0, h, out[i]);
    if (!ok) return false;
  }
  return true;
}

// Points of equal arc-length spacing ~dx along a closed polyline, staggered by `stagger` spacings.
void ring_points(const std::vector<Vec2>& pts, double dx, double stagger, std::vector<Vec2>& out) {
  std::vector<double> s;
  const double length = arc_lengths(pts, s);
  const long count = std::max<long>(3, std::lround(length / dx));
  std::size_t seg = 0;
  const std::size_t m = pts.size();
  for (long i = 0; i < count; ++i) {
    const double target = length * (static_cast<double>(i) + stagger) / static_cast<double>(count);
    while (seg + 1 < m && s[seg + 1] <= target) ++seg;
    const Vec2& a = pts[seg];
    const Vec2& b = pts[(seg + 1) % m];
    const double len = (seg + 1 < m ? s[seg + 1] : length) - s[seg];
    const double f = len > 0.0 ? (target - s[seg]) / len : 0.0;
    out.push_back(a + f * (b - a));
  }
}

struct Curve {
  std::vector<Vec2> fine;    // smoothed closed curve at spacing ~dx / 4 (unwrapped coordinates)
  std::vector<Vec2> normal;  // unit normal at each fine point, towards phase 1
  Vec2 lo, hi;               // bounding box of `fine`
  int inside_phase = 0;      // the phase enclosed by the curve
  int rings[2] = {0, 0};     // rings on the phase-0 (-normal) and phase-1 (+normal) sides
};

bool inside_polygon(const std::vector<Vec2>& poly, const Vec2& x) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Vec2& a = poly[i];
    const Vec2& b = poly[j];
    if ((a.y() > x.y()) != (b.y() > x.y()) &&
        x.x() < (b.x() - a.x()) * (x.y() - a.y()) / (b.y() - a.y()) + a.x()) {
      in = !in;
    }
  }
  return in;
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

  // 1. Chains of interface particles.
  std::vector<std::int64_t> iface;
  for (std::int64_t i = 0; i < n; ++i) {
    if (flagged.kind[i] == Kind::fluid && flagged.is_interface(i) && normal[i].squaredNorm() > 0.0) iface.push_back(i);
  }
  const std::size_t m = iface.size();
  std::vector<std::uint8_t> used(m, 0);
  std::vector<std::vector<Vec2>> chains;
  std::vector<std::vector<Vec2>> chain_normals;
  const double reach = 4.0 * dx;
  for (std::size_t start = 0; start < m; ++start) {
    if (used[start] != 0) continue;
    std::vector<Vec2> pts{flagged.position[iface[start]]};
    std::vector<Vec2> nrm{normal[iface[start]]};
    used[start] = 1;
    std::size_t cur = start;
    bool closed = false;
    for (std::size_t guard = 0; guard <= m && !closed; ++guard) {
      const Vec2& xc = flagged.position[iface[cur]];
      const Vec2& nc = normal[iface[cur]];
      // Ahead: along the tangent of the particle's normal and the direction the chain came from
      // (the fitted normal of a particle at a corner can be off by tens of degrees).
      Vec2 t = rot_ccw(nc);
      if (pts.size() >= 2) {
        const Vec2 came = pts.back() - pts[pts.size() - 2];
        if (came.norm() > 0.0) t = (t + came.normalized()).normalized();
      }
      std::size_t best = m;
      double best_r = std::numeric_limits<double>::infinity();
      for (std::size_t j = 0; j < m; ++j) {
        if (used[j] != 0 && !(j == start && pts.size() >= 4)) continue;
        const Vec2 d = domain.delta(xc, flagged.position[iface[j]]);
        const double r = d.norm();
        if (!(r > 0.0) || r > reach || d.dot(t) <= 0.2 * r || normal[iface[j]].dot(nc) <= -0.5) continue;
        if (r < best_r) {
          best_r = r;
          best = j;
        }
      }
      if (best == m) {
        return skip("an interface curve does not close (it stops at " + point_text(xc) +
                    "; interfaces that meet a wall are not remeshed)");
      }
      const Vec2 next = pts.back() + domain.delta(xc, flagged.position[iface[best]]);
      if (best == start) {
        if ((next - pts.front()).norm() > dx) return skip("an interface curve wraps around a periodic axis");
        closed = true;
      } else {
        used[best] = 1;
        pts.push_back(next);
        nrm.push_back(normal[iface[best]]);
        cur = best;
      }
    }
    if (!closed) return skip("an interface curve does not close");
    if (pts.size() < 8) return skip("an interface curve has fewer than 8 particles");
    // Interface particles beside the chain (bunched ones it stepped over) belong to it.
    for (std::size_t j = 0; j < m; ++j) {
      if (used[j] != 0) continue;
      for (const Vec2& x : pts) {
        if (domain.delta(x, flagged.position[iface[j]]).norm() < 2.0 * dx) {
          used[j] = 1;
          break;
        }
      }
    }
    chains.push_back(std::move(pts));
    chain_normals.push_back(std::move(nrm));
  }
  if (chains.empty()) return skip("no interface particles");
  rep.curves = static_cast<int>(chains.size());

  // 2. Smoothed curves, 3. rings.
  const double band = (kRings + 0.5) * dx;
  const Vec2 length = domain.length();
  std::vector<Curve> curves(chains.size());
  std::vector<Vec2> new_x;
  std::vector<std::uint8_t> new_phase;
  std::vector<std::uint8_t> new_layer;
  for (std::size_t c = 0; c < chains.size(); ++c) {
    std::vector<CurveFit> coarse, fine;
    if (!resample(chains[c], dx, 2.0 * dx, coarse)) return skip("an interface curve could not be fitted");
    std::vector<Vec2> q(coarse.size());
    for (std::size_t k = 0; k < coarse.size(); ++k) q[k] = coarse[k].x;
    if (!resample(q, 0.25 * dx, 2.0 * dx, fine)) return skip("an interface curve could not be fitted");
    Curve& cv = curves[c];
    cv.fine.resize(fine.size());
    cv.normal.resize(fine.size());
    // kappa_n: curvature with its centre on the +normal side positive; an offset at distance d
    // along the normal scales the curve's length by 1 - d kappa_n.
    std::vector<double> kappa_n(fine.size());
    double orientation = 0.0;
    for (std::size_t k = 0; k < fine.size(); ++k) {
      const double speed = fine[k].d1.norm();
      if (!(speed > 0.0)) return skip("an interface curve could not be fitted");
      const Vec2 t = fine[k].d1 / speed;
      cv.fine[k] = fine[k].x;
      cv.normal[k] = rot_cw(t);
      kappa_n[k] = (fine[k].d2 - fine[k].d2.dot(t) * t).dot(cv.normal[k]) / (speed * speed);
    }
    for (std::size_t k = 0; k < chains[c].size(); ++k) {
      std::size_t near = 0;
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t f = 0; f < cv.fine.size(); ++f) {
        const double d2 = (cv.fine[f] - chains[c][k]).squaredNorm();
        if (d2 < best) {
          best = d2;
          near = f;
        }
      }
      orientation += cv.normal[near].dot(chain_normals[c][k]);
    }
    if (!(orientation > 0.0)) return skip("an interface curve's normals disagree with the particles'");
    // Rings on each side as far as the offsets keep at least half the curve's length everywhere
    // (towards a centre of curvature they shrink): the band is narrower there.
    for (int side = 0; side < 2; ++side) {
      const double sign = side == 0 ? -1.0 : 1.0;
      int count = 0;
      while (count < kRings) {
        const double d = sign * (count + 1) * dx;
        bool fits = true;
        for (double kn : kappa_n) fits = fits && 1.0 - d * kn >= (count == 0 ? 0.25 : 0.5);
        if (!fits) break;
        ++count;
      }
      if (count == 0) {
        return skip("the interface curves too tightly for a ring of particles on each side (kappa up to " +
                    std::to_string(*std::max_element(kappa_n.begin(), kappa_n.end(), [](double a, double b) {
                      return std::abs(a) < std::abs(b);
                    })) + ")");
      }
      cv.rings[side] = count;
    }
    cv.lo = cv.hi = cv.fine.front();
    for (const Vec2& x : cv.fine) {
      cv.lo = cv.lo.cwiseMin(x);
      cv.hi = cv.hi.cwiseMax(x);
    }
    for (int a = 0; a < 2; ++a) {
      const bool periodic = a == 0 ? domain.periodic_x : domain.periodic_y;
      if (periodic) {
        if (cv.hi[a] - cv.lo[a] + 2.0 * band > 0.5 * length[a]) return skip("an interface curve spans half a period");
      } else if (cv.lo[a] - (kRings + 1.5) * dx < domain.min[a] || cv.hi[a] + (kRings + 1.5) * dx > domain.max[a]) {
        return skip("an interface curve comes within 4.5 spacings of a wall");
      }
    }
    const Vec2 probe = cv.fine.front() + dx * cv.normal.front();
    cv.inside_phase = inside_polygon(cv.fine, probe) ? 1 : 0;
    for (int ring = -cv.rings[0]; ring <= cv.rings[1]; ++ring) {
      std::vector<Vec2> offset(cv.fine.size());
      for (std::size_t k = 0; k < offset.size(); ++k) offset[k] = cv.fine[k] + ring * dx * cv.normal[k];
      const std::size_t first = new_x.size();
      ring_points(offset, dx, (ring & 1) != 0 ? 0.5 : 0.0, new_x);
      for (std::size_t k = first; k < new_x.size(); ++k) {
        new_x[k] = domain.wrap(new_x[k]);
        new_phase.push_back(static_cast<std::uint8_t>(ring < 0 ? 0 : (ring > 0 ? 1 : layer_phase)));
        new_layer.push_back(ring == 0 ? 1 : 0);
      }
    }
  }
  // Distance to the nearest curve, the phase of that side, and that side's band.
  const auto classify = [&](const Vec2& x, double& dist, double& side_band) {
    dist = std::numeric_limits<double>::infinity();
    int phase = -1;
    for (const Curve& cv : curves) {
      const Vec2 xl = cv.fine.front() + domain.delta(cv.fine.front(), x);
      const bool in = inside_polygon(cv.fine, xl);
      double d = std::numeric_limits<double>::infinity();
      if ((xl.array() >= (cv.lo.array() - band)).all() && (xl.array() <= (cv.hi.array() + band)).all()) {
        for (const Vec2& f : cv.fine) d = std::min(d, (f - xl).squaredNorm());
        d = std::sqrt(d);
      } else {
        d = ((cv.lo - xl).cwiseMax(xl - cv.hi)).cwiseMax(0.0).norm();
      }
      if (d < dist) {
        dist = d;
        phase = in ? cv.inside_phase : 1 - cv.inside_phase;
        side_band = (cv.rings[phase] + 0.5) * dx;
      }
    }
    return phase;
  };
  for (std::int64_t i = 0; i < n; ++i) {
    if (old.kind[i] != Kind::fluid) continue;
    double dist = 0.0, side_band = 0.0;
    const int phase = classify(old.position[i], dist, side_band);
    if (dist > band + 1.5 * dx && phase != old.phase[i]) {
      return skip("the fluid-" + std::to_string(old.phase[i]) + " particle at " + point_text(old.position[i]) +
                  " lies on the other side of the interface curves (an interface that was not chained)");
    }
  }
  for (const Vec2& x : fluid_lattice(spec)) {
    double dist = 0.0, side_band = 0.0;
    const int phase = classify(x, dist, side_band);
    if (dist < side_band) continue;
    new_x.push_back(x);
    new_phase.push_back(static_cast<std::uint8_t>(phase));
    new_layer.push_back(0);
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
  std::vector<double> p(nf), pn(nf), po(nf, 0.0), pno(nf, 0.0);
  bool failed = false;
#pragma omp parallel
  {
    std::vector<std::int32_t> found;
    std::vector<Vec2> offsets;
    std::vector<double> phi;
    const auto shape = [&](const Vec2& x, int a) {
      found.clear();
      cells[a].query(x, support, -1, found);
      offsets.resize(found.size());
      for (std::size_t q = 0; q < found.size(); ++q) offsets[q] = domain.delta(x, donor_x[a][found[q]]);
      phi.resize(found.size());
      return mls_shape(offsets, support, MlsOptions{}, phi).basis != MlsBasis::none;
    };
    const auto own = [&](std::int64_t j, int a) { return old.phase[j] == a; };
#pragma omp for schedule(static)
    for (std::int64_t k = 0; k < nf; ++k) {
      const int a = new_phase[k];
      if (!shape(new_x[k], a)) {
#pragma omp atomic write
        failed = true;
        continue;
      }
      Vec2 uk = Vec2::Zero(), ak = Vec2::Zero();
      double pk = 0.0, pnk = 0.0;
      for (std::size_t q = 0; q < found.size(); ++q) {
        const std::int64_t j = donor[a][found[q]];
        uk += phi[q] * old.velocity[j];
        ak += phi[q] * state.acceleration[j];
        pk += phi[q] * (own(j, a) ? old.pressure[j] : old.pressure_other[j]);
        pnk += phi[q] * (own(j, a) ? state.nodal_pressure[j] : state.nodal_pressure_other[j]);
      }
      u[k] = uk;
      acc[k] = ak;
      p[k] = pk;
      pn[k] = pnk;
      if (new_layer[k] == 0) continue;
      const int b = 1 - a;
      if (!shape(new_x[k], b)) {
#pragma omp atomic write
        failed = true;
        continue;
      }
      double pok = 0.0, pnok = 0.0;
      for (std::size_t q = 0; q < found.size(); ++q) {
        const std::int64_t j = donor[b][found[q]];
        pok += phi[q] * (own(j, b) ? old.pressure[j] : old.pressure_other[j]);
        pnok += phi[q] * (own(j, b) ? state.nodal_pressure[j] : state.nodal_pressure_other[j]);
      }
      po[k] = pok;
      pno[k] = pnok;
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
    next.nodal_pressure.push_back(pn[k]);
    next.nodal_pressure_other.push_back(pno[k]);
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
    next.nodal_pressure.push_back(state.nodal_pressure[j]);
    next.nodal_pressure_other.push_back(state.nodal_pressure_other[j]);
  }
  next.check_consistent();
  rep.fluid_after = nf;
  rep.done = true;
  state = std::move(next);
  return rep;
}

}  // namespace mlpgr
