// Slip-wall velocity (apply_wall_velocity): exact for fields the fit's basis holds, and bounded
// where the fluid neighbours are badly spread and the fit would extrapolate far outside their values.
#include <gtest/gtest.h>

#include <cmath>

#include "mlpgr/boundaries.hpp"
#include "mlpgr/neighbours.hpp"

namespace {

using mlpgr::Kind;
using mlpgr::Vec2;

constexpr double kDx = 0.1, kSupport = 2.5 * kDx;

/// One slip wall particle at the origin on the bottom wall (outward normal -y) with fluid
/// particles on the rows y = rows[k] * dx, x = -3..3 dx, velocity (f(x, y), 0).
struct Wall {
  mlpgr::ParticleSet particles;
  mlpgr::WallGeometry walls;
  mlpgr::Domain domain;
  template <class F>
  Wall(std::initializer_list<double> rows, F f) {
    domain.min = Vec2(-1, 0);
    domain.max = Vec2(1, 1);
    particles.add(Vec2(0, 0), Vec2(5, 5), 0, Kind::wall);
    for (double r : rows) {
      for (int c = -3; c <= 3; ++c) {
        const Vec2 x(c * kDx, r * kDx);
        particles.add(x, Vec2(f(x), 0.0), 0, Kind::fluid);
      }
    }
    const std::size_t n = particles.size();
    walls.normal.assign(n, Vec2::Zero());
    walls.normal[0] = Vec2(0, -1);
    walls.anchor.assign(n, -1);
    walls.anchor[0] = 0;
    walls.no_slip.assign(n, 0);
  }
  double wall_velocity() {
    const mlpgr::NeighbourList nb = mlpgr::find_neighbours(particles.position, domain, kSupport);
    mlpgr::apply_wall_velocity(particles, walls, domain, nb.offsets, nb.indices, kSupport);
    EXPECT_EQ(particles.velocity[0].y(), 0.0) << "no normal velocity on a slip wall";
    return particles.velocity[0].x();
  }
};

}  // namespace

TEST(SlipWall, ReproducesAFieldWithZeroNormalGradient) {
  // u_t = 1 + 0.5 s - 30 n^2 is in the basis [1, s, s^2, n^2]: the wall value is 1 exactly. It is
  // above every neighbour's value (at most 0.85): a wall extremum of a profile symmetric about the
  // wall stays within the bound.
  Wall w({1, 2}, [](const Vec2& x) { return 1.0 + 0.5 * x.x() - 30.0 * x.y() * x.y(); });
  EXPECT_NEAR(w.wall_velocity(), 1.0, 1e-12);
}

TEST(SlipWall, ExtrapolationFromBadlySpreadNeighboursIsBounded) {
  // Only the rows 2 dx and 2.4 dx away, with a steep profile (n / dx)^6: the n^2 fit through them
  // extrapolates to 64 - 4 (191.1 - 64) / 1.76 = -225 at the wall, far below every value. The bound
  // is the neighbours' range widened by itself: [64 - 127.1, 191.1 + 127.1].
  Wall w({2.0, 2.4}, [](const Vec2& x) { return std::pow(x.y() / kDx, 6); });
  const double lo = 64.0, hi = std::pow(2.4, 6);
  EXPECT_NEAR(w.wall_velocity(), lo - (hi - lo), 1e-9);
}
