// Interface particle identification and interface geometry, method-notes §6-7; see interface.hpp.
#include "mlpgr/interface.hpp"

#include <cmath>
#include <limits>

#include "mlpgr/curvature.hpp"
#include "mlpgr/errors.hpp"
#include "mlpgr/mls.hpp"

namespace mlpgr {

std::int64_t identify_interface(ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours,
                                const std::vector<Fluid>& fluids, double spacing, double radius, double threshold,
                                int layer_phase) {
  if (!(radius > 0.0) || !(spacing > 0.0)) throw InputError("identify_interface: radius and spacing must be > 0");
  const std::int64_t n = static_cast<std::int64_t>(particles.size());
  double rho_min = 0.0, rho_max = 0.0;
  for (std::size_t f = 0; f < fluids.size(); ++f) {
    rho_min = f == 0 ? fluids[f].density : std::min(rho_min, fluids[f].density);
    rho_max = f == 0 ? fluids[f].density : std::max(rho_max, fluids[f].density);
  }
  const bool by_density = rho_max > rho_min;
  const double drho = rho_max - rho_min;
  std::int64_t count = 0;
#pragma omp parallel for schedule(dynamic, 64) reduction(+ : count)
  for (std::int64_t i = 0; i < n; ++i) {
    particles.flags[i] &= static_cast<std::uint8_t>(~flag::interface);
    if (particles.kind[i] != Kind::fluid) continue;
    const auto pi = particles.phase[i];
    if (layer_phase >= 0 && pi != layer_phase) continue;
    double sum_w = 0.0, sum_g = 0.0;
    bool other_near = false;
    for (std::int32_t j : neighbours.of(i)) {
      if (particles.kind[j] != Kind::fluid) continue;
      const bool other = particles.phase[j] != pi;
      other_near = other_near || other;
      const double r = domain.delta(particles.position[i], particles.position[j]).norm();
      if (r >= radius || r == 0.0) continue;
      const double w = quartic_weight(r / radius);
      sum_w += w;
      if (other) {
        const double contrast =
            by_density ? std::abs(fluids[particles.phase[j]].density - fluids[pi].density) / drho : 1.0;
        sum_g += contrast * w * spacing / r;
      }
    }
    const bool marked = sum_w > 0.0 ? sum_g / sum_w > threshold : other_near;
    if (marked) {
      particles.flags[i] |= flag::interface;
      ++count;
    }
  }
  // Where the interface stretches, the gap across it opens beyond r_c and the criterion above
  // leaves holes in the layer, through which the other phase's stencils would see past the
  // interface (seen on Rayleigh-Taylor). So the nearest layer-phase particle of every other-phase
  // particle next to it is an interface particle as well.
  if (layer_phase >= 0) {
    for (std::int64_t j = 0; j < n; ++j) {
      if (particles.kind[j] != Kind::fluid || particles.phase[j] == layer_phase) continue;
      std::int32_t nearest = -1;
      double best = std::numeric_limits<double>::infinity();
      for (std::int32_t i : neighbours.of(j)) {
        if (particles.kind[i] != Kind::fluid || particles.phase[i] != layer_phase) continue;
        const double d2 = domain.delta(particles.position[j], particles.position[i]).squaredNorm();
        if (d2 < best) {
          best = d2;
          nearest = i;
        }
      }
      if (nearest >= 0 && !particles.is_interface(nearest)) {
        particles.flags[nearest] |= flag::interface;
        ++count;
      }
    }
  }
  return count;
}

int interface_layer_phase(const std::vector<Fluid>& fluids) {
  if (fluids.size() < 2) return 0;
  return fluids[1].density > fluids[0].density ? 1 : 0;
}

InterfaceGeometry interface_geometry(const ParticleSet& particles, const Domain& domain,
                                     const NeighbourList& neighbours, double fit_radius, double smoothing_radius) {
  const std::int64_t n = static_cast<std::int64_t>(particles.size());
  InterfaceGeometry g;
  g.normal.assign(n, Vec2::Zero());
  g.kappa.assign(n, 0.0);
  g.fitted.assign(n, 0);
  std::vector<std::int32_t> members;
  std::vector<Vec2> points;
  for (std::int64_t i = 0; i < n; ++i) {
    if (particles.is_interface(i)) {
      members.push_back(static_cast<std::int32_t>(i));
      points.push_back(particles.position[i]);
    }
  }
  if (members.empty()) return g;
  const NeighbourList near = find_neighbours(points, domain, fit_radius);
  const std::int64_t m = static_cast<std::int64_t>(members.size());
  std::int64_t failed = 0;
#pragma omp parallel reduction(+ : failed)
  {
    std::vector<Vec2> offsets;
#pragma omp for schedule(static)
    for (std::int64_t k = 0; k < m; ++k) {
      const std::int32_t i = members[k];
      const Vec2& xi = particles.position[i];
      // Side of phase 1: weighted offsets to phase-1 fluid neighbours minus those to phase 0
      // (interface particles left out).
      Vec2 side = Vec2::Zero();
      double reach = 0.0;
      for (std::int32_t j : neighbours.of(i)) reach = std::max(reach, domain.delta(xi, particles.position[j]).norm());
      for (std::int32_t j : neighbours.of(i)) {
        // Other interface particles lie along the interface and, on a curved one, on its concave
        // side: they only bias the direction (on a ring of the conforming layout with a 1.5 dx
        // list they flipped it at 3 of 63 particles).
        if (particles.kind[j] != Kind::fluid || particles.is_interface(j)) continue;
        const Vec2 d = domain.delta(xi, particles.position[j]);
        const double w = quartic_weight(d.norm() / (1.0001 * reach));
        side += (particles.phase[j] == 1 ? w : -w) * d;
      }
      offsets.clear();
      for (std::int32_t q : near.of(k)) offsets.push_back(domain.delta(xi, points[q]));
      const CurveFit fit = fit_interface_curve(offsets, fit_radius, side);
      if (fit.ok && side.squaredNorm() > 0.0) {
        g.normal[i] = fit.normal;
        g.kappa[i] = fit.kappa;
        g.fitted[i] = 1;
      } else {
        ++failed;
        const double s = side.norm();
        if (s > 0.0) g.normal[i] = side / s;
      }
    }
  }
  g.failed_fits = failed;
  if (smoothing_radius > 0.0) {
    // kappa_i <- sum_j w_ij kappa_j / sum_j w_ij over the fitted interface particles within the
    // smoothing radius (i included, quartic weight): the fits of neighbouring particles share most
    // of their points, so their errors from the particles' scatter about the curve are correlated
    // only in part, and the average removes much of it.
    // The fit's list serves when the radii agree (a conditional with a temporary would copy it).
    NeighbourList wider;
    if (smoothing_radius != fit_radius) wider = find_neighbours(points, domain, smoothing_radius);
    const NeighbourList& around = smoothing_radius == fit_radius ? near : wider;
    std::vector<double> smoothed(m, 0.0);
#pragma omp parallel for schedule(static)
    for (std::int64_t k = 0; k < m; ++k) {
      const std::int32_t i = members[k];
      if (!g.fitted[i]) continue;
      double sum_w = 1.0, sum = g.kappa[i];
      for (std::int32_t q : around.of(k)) {
        const std::int32_t j = members[q];
        if (j == i || !g.fitted[j]) continue;
        const double r = domain.delta(points[k], points[q]).norm();
        if (r >= smoothing_radius) continue;
        const double w = quartic_weight(r / smoothing_radius);
        sum_w += w;
        sum += w * g.kappa[j];
      }
      smoothed[k] = sum / sum_w;
    }
    for (std::int64_t k = 0; k < m; ++k) {
      if (g.fitted[members[k]]) g.kappa[members[k]] = smoothed[k];
    }
  }
  return g;
}

}  // namespace mlpgr
