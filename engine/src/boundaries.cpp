#include "mlpgr/boundaries.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "mlpgr/errors.hpp"
#include "mlpgr/mls.hpp"

namespace mlpgr {

WallGeometry classify_walls(const ParticleSet& particles, const Domain& domain, const Boundaries& boundaries,
                            double spacing) {
  const std::size_t n = particles.size();
  WallGeometry walls;
  walls.normal.assign(n, Vec2::Zero());
  walls.anchor.assign(n, -1);
  walls.no_slip.assign(n, 0);
  const double tol = 1e-6 * spacing;

  std::vector<std::int32_t> wall_ids;
  for (std::size_t i = 0; i < n; ++i) {
    if (particles.kind[i] != Kind::wall) continue;
    const Vec2& x = particles.position[i];
    Vec2 normal = Vec2::Zero();
    bool no_slip = false;
    int sides = 0, slip_sides = 0;
    auto side = [&](bool on, BoundaryType type, const Vec2& out) {
      if (!on || type == BoundaryType::periodic) return;
      normal += out;
      ++sides;
      if (type == BoundaryType::no_slip) no_slip = true;
      if (type == BoundaryType::slip) ++slip_sides;
    };
    side(std::abs(x.x() - domain.min.x()) < tol, boundaries.left, Vec2(-1, 0));
    side(std::abs(x.x() - domain.max.x()) < tol, boundaries.right, Vec2(1, 0));
    side(std::abs(x.y() - domain.min.y()) < tol, boundaries.bottom, Vec2(0, -1));
    side(std::abs(x.y() - domain.max.y()) < tol, boundaries.top, Vec2(0, 1));
    if (sides == 0) {
      throw InputError("wall particle " + std::to_string(particles.id[i]) + " at (" + std::to_string(x.x()) + ", " +
                       std::to_string(x.y()) + ") lies on no walled side of the domain");
    }
    // A corner between two slip walls cannot slide along both: it is held like a no-slip one.
    if (slip_sides > 1) no_slip = true;
    walls.normal[i] = normal.normalized();
    walls.no_slip[i] = no_slip ? 1 : 0;
    walls.anchor[i] = static_cast<std::int32_t>(i);
    wall_ids.push_back(static_cast<std::int32_t>(i));
  }

  // Each dummy's nearest wall particle (the first in wall order among equals), searched over all
  // of them: 1500 x 480 pairs on the bubble at dx = 1/80, in parallel (every remeshing redoes it).
  // A dummy with none near keeps anchor -1; the first such one is reported below.
  const auto count = static_cast<std::int64_t>(n);
#pragma omp parallel for schedule(dynamic, 64) if (count > 2048)
  for (std::int64_t i = 0; i < count; ++i) {
    if (particles.kind[i] != Kind::dummy) continue;
    const Vec2& x = particles.position[i];
    double best = std::numeric_limits<double>::infinity();
    std::int32_t best_id = -1;
    for (std::int32_t w : wall_ids) {
      const double d = domain.delta(x, particles.position[w]).squaredNorm();
      if (d < best - 1e-12 * spacing * spacing) {
        best = d;
        best_id = w;
      }
    }
    if (best_id >= 0 && best <= 25.0 * spacing * spacing + tol) walls.anchor[i] = best_id;
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (particles.kind[i] == Kind::dummy && walls.anchor[i] < 0) {
      throw InputError("dummy particle " + std::to_string(particles.id[i]) + " has no wall particle within 5 spacings");
    }
  }
  return walls;
}

void apply_wall_velocity(ParticleSet& particles, const WallGeometry& walls, const Domain& domain,
                         std::span<const std::int64_t> nb_offsets, std::span<const std::int32_t> nb_indices,
                         double support) {
  const std::int64_t n = static_cast<std::int64_t>(particles.size());
#pragma omp parallel for schedule(static)
  for (std::int64_t i = 0; i < n; ++i) {
    if (particles.kind[i] != Kind::wall) continue;
    if (walls.no_slip[i]) {
      particles.velocity[i].setZero();
      continue;
    }
    const Vec2 nrm = walls.normal[i];
    const Vec2 tan(-nrm.y(), nrm.x());
    // Weighted least squares for u_t with basis [1, s, s^2, n^2] (scaled by the support).
    Eigen::Matrix4d a = Eigen::Matrix4d::Zero();
    Eigen::Vector4d rhs = Eigen::Vector4d::Zero();
    int used = 0;
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (std::int64_t k = nb_offsets[i]; k < nb_offsets[i + 1]; ++k) {
      const std::int32_t j = nb_indices[k];
      if (particles.kind[j] != Kind::fluid) continue;
      const Vec2 d = domain.delta(particles.position[i], particles.position[j]);
      const double w = quartic_weight(d.norm() / support);
      if (w <= 0.0) continue;
      const double s = d.dot(tan) / support, m = d.dot(nrm) / support;
      const Eigen::Vector4d p(1.0, s, s * s, m * m);
      a += w * p * p.transpose();
      const double uj = particles.velocity[j].dot(tan);
      rhs += w * p * uj;
      lo = std::min(lo, uj);
      hi = std::max(hi, uj);
      ++used;
    }
    double ut = 0.0;
    if (used >= 4) {
      Eigen::LDLT<Eigen::Matrix4d> ldlt(a);
      if (ldlt.info() == Eigen::Success && ldlt.rcond() > 1e-12) ut = ldlt.solve(rhs)[0];
      // The fit extrapolates to the wall: a poorly spread set of fluid neighbours (a gap along the
      // wall) made it overshoot to 1.7 next to speeds of 0.2 (rising bubble, dx = 1/40, t = 0.64),
      // and the slip wall then drove the flow. A genuine wall extremum (a profile symmetric about
      // the wall) exceeds the neighbours' range by much less than that range, so the value is
      // bounded to the range widened by itself on each side.
      const double margin = hi - lo;
      ut = std::clamp(ut, lo - margin, hi + margin);
    }
    particles.velocity[i] = ut * tan;
  }
  for (std::int64_t i = 0; i < n; ++i) {
    if (particles.kind[i] == Kind::dummy) particles.velocity[i] = particles.velocity[walls.anchor[i]];
  }
}

}  // namespace mlpgr
