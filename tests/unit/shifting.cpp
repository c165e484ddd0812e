// Phase-aware particle shifting (engine/include/mlpgr/shifting.hpp): a particle pressed against the
// interface is moved away from it, one with room towards the interface is not moved towards it,
// and interface particles move along the interface only.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "mlpgr/interface.hpp"
#include "mlpgr/neighbours.hpp"
#include "mlpgr/shifting.hpp"

namespace {

using mlpgr::Kind;
using mlpgr::Vec2;

struct Layers {
  mlpgr::ParticleSet p;
  mlpgr::Domain domain;
  std::size_t pressed = 0, loose = 0;
};

// Periodic box [0,1]^2, lattice dx = 1/20; phase 0 below y = 0.5, phase 1 above. The phase-1 layer
// row (y = 0.525) is the interface. One phase-0 particle (x = 0.275) is pressed up to 0.3 dx below
// the layer; another (x = 0.725) sits 0.6 dx lower than its row, away from the interface.
Layers make_layers() {
  Layers l;
  const double dx = 0.05;
  l.domain.min = Vec2(0, 0);
  l.domain.max = Vec2(1, 1);
  l.domain.periodic_x = l.domain.periodic_y = true;
  for (int j = 0; j < 20; ++j) {
    for (int i = 0; i < 20; ++i) {
      Vec2 x((i + 0.5) * dx, (j + 0.5) * dx);
      const std::uint8_t phase = x.y() < 0.5 ? 0 : 1;
      if (j == 9 && i == 5) {
        x.y() = 0.525 - 0.3 * dx;
        l.pressed = l.p.size();
      }
      if (j == 9 && i == 14) {
        x.y() -= 0.6 * dx;
        l.loose = l.p.size();
      }
      l.p.add(x, Vec2(1.0, 0.0), phase, Kind::fluid);
      if (j == 10) l.p.flags.back() |= mlpgr::flag::interface;
    }
  }
  return l;
}

}  // namespace

TEST(PhaseAwareShifting, MovesAwayFromTheInterfaceNeverTowardsIt) {
  Layers l = make_layers();
  const double dx = 0.05;
  const mlpgr::ParticleSet before = l.p;
  const auto nb = mlpgr::find_neighbours(l.p.position, l.domain, 2.5 * dx);
  mlpgr::shift_particles(l.p, l.domain, nb, dx, 0.01, 2.0);
  const Vec2 pressed = l.domain.delta(before.position[l.pressed], l.p.position[l.pressed]);
  const Vec2 loose = l.domain.delta(before.position[l.loose], l.p.position[l.loose]);
  std::printf("shift of the pressed particle (%.3g, %.3g) dx, of the loose one (%.3g, %.3g) dx\n",
              pressed.x() / dx, pressed.y() / dx, loose.x() / dx, loose.y() / dx);
  EXPECT_LT(pressed.y(), -1e-3 * dx);  // away from the layer above it
  EXPECT_LE(loose.y(), 1e-12);         // the gap above it is towards the interface: not closed
  // Interface particles move along the layer only (here x), by the concentration's tangential
  // gradient: the layer particles beside the pressed one are pushed apart.
  double along = 0.0;
  for (std::size_t i = 0; i < l.p.size(); ++i) {
    if (!before.is_interface(i)) continue;
    const Vec2 d = l.domain.delta(before.position[i], l.p.position[i]);
    EXPECT_LE(std::abs(d.y()), 0.2 * std::abs(d.x()) + 1e-12) << "interface particle " << i;
    along = std::max(along, std::abs(d.x()));
  }
  EXPECT_GT(along, 1e-3 * dx);
}
