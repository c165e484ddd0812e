// The case builder (issue 4, part 2): lattice layout, painter's order, regions, walls, dummies,
// velocities. The expected counts and positions are worked out by hand from the layout documented
// in mlpgr/case.hpp (walls on the box sides, fluid points strictly inside on walled axes, half-offset
// points on periodic axes), never taken from the builder itself.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <set>
#include <tuple>

#include "mlpgr/case.hpp"
#include "mlpgr/errors.hpp"

namespace {

using mlpgr::BoundaryType;
using mlpgr::CaseSpec;
using mlpgr::Kind;
using mlpgr::Vec2;

// Exact for coordinates that are multiples of the spacings used below (binary fractions).
constexpr double kExact = 1e-12;

CaseSpec box_case(Vec2 max, double dx, BoundaryType x_type, BoundaryType y_type) {
  CaseSpec spec;
  spec.name = "test";
  spec.domain.min = Vec2(0.0, 0.0);
  spec.domain.max = max;
  spec.boundaries = {x_type, x_type, y_type, y_type};
  spec.domain.periodic_x = x_type == BoundaryType::periodic;
  spec.domain.periodic_y = y_type == BoundaryType::periodic;
  spec.fluids = {{"a", 1.0, 0.1}, {"b", 2.0, 0.2}};
  spec.fill = {{0, mlpgr::BoxRegion{Vec2(0.0, 0.0), max}, Vec2(0.0, 0.0), std::nullopt}};
  spec.spacing = dx;
  return spec;
}

std::array<std::size_t, 3> kind_counts(const mlpgr::ParticleSet& p) {
  std::array<std::size_t, 3> n{0, 0, 0};
  for (Kind k : p.kind) ++n[static_cast<int>(k)];
  return n;
}

using Key = std::tuple<long, long>;
Key key_of(const Vec2& x, double dx) { return {std::lround(x.x() / dx * 2), std::lround(x.y() / dx * 2)}; }

TEST(CaseBuilderLattice, WalledBoxCountsAndPositions) {
  // [0,1] x [0,2], dx = 1/4: N = 4 x 8 intervals. Fluid (N-1) per walled axis: 3 x 7 = 21.
  // Walls: the boundary of the 5 x 9 point grid, 2*5 + 2*9 - 4 = 24. Dummies, 3 layers:
  // (5+6) x (9+6) - 5 x 9 = 120.
  const double dx = 0.25;
  const CaseSpec spec = box_case(Vec2(1.0, 2.0), dx, BoundaryType::no_slip, BoundaryType::slip);
  const auto p = mlpgr::build_particles(spec, 3);
  p.check_consistent();
  EXPECT_EQ(kind_counts(p), (std::array<std::size_t, 3>{21, 24, 120}));

  // Expected point sets, generated independently: x = i dx.
  std::set<Key> fluid, wall, dummy;
  for (int j = -3; j <= 11; ++j) {
    for (int i = -3; i <= 7; ++i) {
      const Vec2 x(i * dx, j * dx);
      const bool out = i < 0 || i > 4 || j < 0 || j > 8;
      const bool on = !out && (i == 0 || i == 4 || j == 0 || j == 8);
      (out ? dummy : on ? wall : fluid).insert(key_of(x, dx));
    }
  }
  std::set<Key> got[3];
  for (std::size_t k = 0; k < p.size(); ++k) {
    EXPECT_TRUE(got[static_cast<int>(p.kind[k])].insert(key_of(p.position[k], dx)).second)
        << "duplicate point";
    const Vec2 snapped =
        Vec2(std::get<0>(key_of(p.position[k], dx)), std::get<1>(key_of(p.position[k], dx))) * dx / 2;
    EXPECT_NEAR((p.position[k] - snapped).norm(), 0.0, kExact) << "off the lattice";
  }
  EXPECT_EQ(got[0], fluid);
  EXPECT_EQ(got[1], wall);
  EXPECT_EQ(got[2], dummy);
}

TEST(CaseBuilderLattice, BlocksInOrderAndIdsConsecutive) {
  const CaseSpec spec = box_case(Vec2(1.0, 1.0), 0.125, BoundaryType::no_slip, BoundaryType::no_slip);
  const auto p = mlpgr::build_particles(spec, 2);
  EXPECT_TRUE(std::is_sorted(p.kind.begin(), p.kind.end()));  // fluid, then wall, then dummy
  for (std::size_t k = 0; k < p.size(); ++k) EXPECT_EQ(p.id[k], static_cast<std::int64_t>(k));
}

TEST(CaseBuilderLattice, PeriodicXWalledY) {
  // [0,1] x [0,2], dx = 1/4, periodic in x: 4 half-offset columns x = 1/8, 3/8, 5/8, 7/8;
  // fluid 4 x 7 = 28; walls only top and bottom, 2 x 4 = 8; dummies 2 sides x 2 layers x 4 = 16.
  const double dx = 0.25;
  const CaseSpec spec = box_case(Vec2(1.0, 2.0), dx, BoundaryType::periodic, BoundaryType::no_slip);
  const auto p = mlpgr::build_particles(spec, 2);
  EXPECT_EQ(kind_counts(p), (std::array<std::size_t, 3>{28, 8, 16}));
  std::set<double> columns;
  for (std::size_t k = 0; k < p.size(); ++k) {
    columns.insert(p.position[k].x());
    if (p.kind[k] == Kind::wall) {
      EXPECT_TRUE(p.position[k].y() == 0.0 || p.position[k].y() == 2.0);
    }
    if (p.kind[k] == Kind::dummy) {
      EXPECT_TRUE(p.position[k].y() < 0.0 || p.position[k].y() > 2.0);
    }
  }
  EXPECT_EQ(columns, (std::set<double>{0.125, 0.375, 0.625, 0.875}));
}

TEST(CaseBuilderLattice, FullyPeriodicHasNoWalls) {
  const CaseSpec spec = box_case(Vec2(1.0, 0.5), 0.125, BoundaryType::periodic, BoundaryType::periodic);
  const auto p = mlpgr::build_particles(spec, 3);
  EXPECT_EQ(kind_counts(p), (std::array<std::size_t, 3>{8 * 4, 0, 0}));
}

TEST(CaseBuilderLattice, WallsExactlyOnTheBoxForInexactSpacing) {
  // dx = 1/60 is not a binary fraction; coordinates min + L i / N still land exactly on the sides.
  const CaseSpec spec = box_case(Vec2(1.0, 2.0), 1.0 / 60.0, BoundaryType::no_slip, BoundaryType::no_slip);
  const auto p = mlpgr::build_particles(spec, 3);
  EXPECT_EQ(kind_counts(p)[0], 59u * 119u);
  double max_wall_x = -1, max_wall_y = -1, min_dummy_y = 1;
  for (std::size_t k = 0; k < p.size(); ++k) {
    if (p.kind[k] == Kind::wall) {
      max_wall_x = std::max(max_wall_x, p.position[k].x());
      max_wall_y = std::max(max_wall_y, p.position[k].y());
    }
    if (p.kind[k] == Kind::dummy) min_dummy_y = std::min(min_dummy_y, p.position[k].y());
    if (p.kind[k] == Kind::fluid) {
      EXPECT_GT(p.position[k].x(), 0.0);
      EXPECT_LT(p.position[k].x(), 1.0);
    }
  }
  EXPECT_EQ(max_wall_x, 1.0);
  EXPECT_EQ(max_wall_y, 2.0);
  EXPECT_NEAR(min_dummy_y, -3.0 / 60.0, kExact);
}

TEST(CaseBuilderLattice, SpacingMustFitTheDomain) {
  CaseSpec spec = box_case(Vec2(1.0, 1.0), 0.03, BoundaryType::no_slip, BoundaryType::no_slip);
  EXPECT_THROW((void)mlpgr::build_particles(spec, 3), mlpgr::InputError);  // 1 / 0.03 = 33.3
  spec.spacing = 1.0 / (40.0 + 4e-4);  // within lattice_tolerance (1e-3) of 40 intervals
  EXPECT_EQ(mlpgr::lattice_intervals(spec), (std::array<int, 2>{40, 40}));
  spec.spacing = 1.0 / 40.01;  // 0.01 off: rejected
  EXPECT_THROW((void)mlpgr::lattice_intervals(spec), mlpgr::InputError);
  spec.spacing = 0.0;
  EXPECT_THROW((void)mlpgr::build_particles(spec, 3), mlpgr::InputError);
  spec.spacing = 1.0;  // one interval: no fluid point between the walls
  EXPECT_THROW((void)mlpgr::build_particles(spec, 3), mlpgr::InputError);
}

TEST(CaseBuilderLattice, InconsistentSpecsAreInputErrors) {
  CaseSpec spec = box_case(Vec2(1.0, 1.0), 0.25, BoundaryType::no_slip, BoundaryType::no_slip);
  spec.boundaries.right = BoundaryType::periodic;  // a single periodic side
  EXPECT_THROW((void)mlpgr::build_particles(spec, 3), mlpgr::InputError);
  spec = box_case(Vec2(1.0, 1.0), 0.25, BoundaryType::periodic, BoundaryType::no_slip);
  spec.domain.periodic_x = false;  // Domain flags disagree with the boundary types
  EXPECT_THROW((void)mlpgr::build_particles(spec, 3), mlpgr::InputError);
  spec = box_case(Vec2(1.0, 1.0), 0.25, BoundaryType::no_slip, BoundaryType::no_slip);
  spec.fill[0].fluid = 2;  // only fluids 0 and 1 exist
  EXPECT_THROW((void)mlpgr::build_particles(spec, 3), mlpgr::InputError);
  spec.fill[0].fluid = 0;
  spec.fill[0].region = mlpgr::CircleRegion{Vec2(0.5, 0.5), 0.3};  // corners of the lattice uncovered
  EXPECT_THROW((void)mlpgr::build_particles(spec, 3), mlpgr::InputError);
  EXPECT_THROW(
      (void)mlpgr::build_particles(box_case(Vec2(1, 1), 0.25, BoundaryType::slip, BoundaryType::slip), -1),
      mlpgr::InputError);
}

TEST(CaseBuilderFill, PaintersOrderLaterEntriesWin) {
  CaseSpec spec = box_case(Vec2(1.0, 1.0), 0.0625, BoundaryType::no_slip, BoundaryType::no_slip);
  spec.fill.push_back({1, mlpgr::CircleRegion{Vec2(0.5, 0.5), 0.3}, Vec2(0, 0), std::nullopt});
  spec.fill.push_back(
      {0, mlpgr::BoxRegion{Vec2(0.4375, 0.4375), Vec2(0.5625, 0.5625)}, Vec2(0, 0), std::nullopt});
  const auto p = mlpgr::build_particles(spec, 0);
  for (std::size_t k = 0; k < p.size(); ++k) {
    if (p.kind[k] != Kind::fluid) continue;
    const Vec2& x = p.position[k];
    const bool in_inner =
        std::abs(x.x() - 0.5) <= 0.0625 + kExact && std::abs(x.y() - 0.5) <= 0.0625 + kExact;
    const bool in_circle = (x - Vec2(0.5, 0.5)).norm() <= 0.3;
    EXPECT_EQ(p.phase[k], in_inner ? 0 : in_circle ? 1 : 0) << x.transpose();
  }
  EXPECT_EQ(mlpgr::fill_entry_at(spec, Vec2(0.5, 0.5)), 2);
  EXPECT_EQ(mlpgr::fill_entry_at(spec, Vec2(0.5, 0.75)), 1);
  EXPECT_EQ(mlpgr::fill_entry_at(spec, Vec2(0.05, 0.05)), 0);
  // Reversing the last two entries lets the circle paint over the inner box.
  std::swap(spec.fill[1], spec.fill[2]);
  const auto q = mlpgr::build_particles(spec, 0);
  for (std::size_t k = 0; k < q.size(); ++k) {
    if ((q.position[k] - Vec2(0.5, 0.5)).norm() < 1e-12) {
      EXPECT_EQ(q.phase[k], 1);
    }
  }
}

TEST(CaseBuilderFill, VelocitiesComeFromTheirEntry) {
  CaseSpec spec = box_case(Vec2(1.0, 1.0), 0.125, BoundaryType::periodic, BoundaryType::periodic);
  spec.fill[0].velocity = Vec2(0.5, -0.25);
  spec.fill.push_back({1, mlpgr::BoxRegion{Vec2(0.0, 0.5), Vec2(1.0, 1.0)}, Vec2(2.0, 0.0), std::nullopt});
  const auto p = mlpgr::build_particles(spec, 0);
  for (std::size_t k = 0; k < p.size(); ++k) {
    const Vec2 expected = p.position[k].y() >= 0.5 ? Vec2(2.0, 0.0) : Vec2(0.5, -0.25);
    EXPECT_EQ(p.velocity[k], expected);
    EXPECT_EQ(p.phase[k], p.position[k].y() >= 0.5 ? 1 : 0);
  }
}

TEST(CaseBuilderFill, TaylorGreenFieldIsTheAnalyticVortex) {
  // u = U sin(k x) cos(k y), v = -U cos(k x) sin(k y) (Taylor & Green 1937), plus the constant velocity.
  CaseSpec spec = box_case(Vec2(1.0, 1.0), 0.125, BoundaryType::periodic, BoundaryType::periodic);
  spec.fill[0].velocity = Vec2(0.1, 0.0);
  spec.fill[0].taylor_green = mlpgr::TaylorGreenVelocity{2.0, 1.0, Vec2(0.0, 0.0)};
  const auto p = mlpgr::build_particles(spec, 0);
  const double k = 2.0 * std::numbers::pi;
  double mean_v = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec2& x = p.position[i];
    EXPECT_NEAR(p.velocity[i].x(), 0.1 + 2.0 * std::sin(k * x.x()) * std::cos(k * x.y()), 1e-14);
    EXPECT_NEAR(p.velocity[i].y(), -2.0 * std::cos(k * x.x()) * std::sin(k * x.y()), 1e-14);
    mean_v += p.velocity[i].y();  // the vortex has zero mean velocity over whole periods
  }
  EXPECT_NEAR(mean_v, 0.0, 1e-12);
}

TEST(CaseBuilderWalls, WallAndDummyPhaseFromTheFillAtTheNearestBoxPoint) {
  // Two layers: fluid 1 above y = 0.5. Wall and dummy particles take the phase of the fill at the
  // nearest point of the box: below y = 0.5 phase 0, above phase 1, on either side wall too.
  CaseSpec spec = box_case(Vec2(1.0, 1.0), 0.125, BoundaryType::no_slip, BoundaryType::no_slip);
  spec.fill.push_back({1, mlpgr::BoxRegion{Vec2(0.0, 0.5), Vec2(1.0, 1.0)}, Vec2(0, 0), std::nullopt});
  const auto p = mlpgr::build_particles(spec, 3);
  std::size_t checked = 0;
  for (std::size_t k = 0; k < p.size(); ++k) {
    if (p.kind[k] == Kind::fluid) continue;
    const double y_box = std::clamp(p.position[k].y(), 0.0, 1.0);
    EXPECT_EQ(p.phase[k], y_box >= 0.5 ? 1 : 0) << p.position[k].transpose();
    EXPECT_EQ(p.velocity[k], Vec2::Zero());
    ++checked;
  }
  EXPECT_EQ(checked, 4u * 8u + 15u * 15u - 9u * 9u);  // walls + dummies of a 9 x 9 point grid, 3 layers
}

TEST(CaseBuilderWalls, FallbackToTheNearestFluidPoint) {
  // The fill covers every fluid point but not the walls (a box strictly inside the domain):
  // walls then take the phase of the nearest fluid lattice point.
  CaseSpec spec = box_case(Vec2(1.0, 1.0), 0.25, BoundaryType::no_slip, BoundaryType::no_slip);
  spec.fill = {{1, mlpgr::BoxRegion{Vec2(0.2, 0.2), Vec2(0.8, 0.8)}, Vec2(0, 0), std::nullopt}};
  const auto p = mlpgr::build_particles(spec, 1);
  for (std::size_t k = 0; k < p.size(); ++k) EXPECT_EQ(p.phase[k], 1);
}

TEST(CaseBuilderWalls, DummyLayersFromTheSupportRadius) {
  mlpgr::MethodOptions m;
  EXPECT_EQ(mlpgr::dummy_layers_for(m), 3);  // default r_s = 2.5 dx
  m.support_radius = 2.0;
  EXPECT_EQ(mlpgr::dummy_layers_for(m), 2);
  m.support_radius = 2.0 + 1e-12;  // a rounded 2 stays 2
  EXPECT_EQ(mlpgr::dummy_layers_for(m), 2);
  m.support_radius = 2.1;
  EXPECT_EQ(mlpgr::dummy_layers_for(m), 3);
  // Dummies reach exactly `layers` spacings beyond each wall.
  const CaseSpec spec = box_case(Vec2(1.0, 1.0), 0.25, BoundaryType::no_slip, BoundaryType::no_slip);
  const auto p = mlpgr::build_particles(spec, 2);
  double lo = 0, hi = 0;
  for (const Vec2& x : p.position) {
    lo = std::min(lo, x.minCoeff());
    hi = std::max(hi, x.maxCoeff());
  }
  EXPECT_DOUBLE_EQ(lo, -0.5);
  EXPECT_DOUBLE_EQ(hi, 1.5);
}

TEST(CaseRegions, BoxBoundaryInclusive) {
  const mlpgr::Region r = mlpgr::BoxRegion{Vec2(1.0, 1.0), Vec2(3.0, 2.0)};
  EXPECT_TRUE(mlpgr::contains(r, Vec2(1.0, 1.0)));
  EXPECT_TRUE(mlpgr::contains(r, Vec2(3.0, 2.0)));
  // 0.1 * 3 = 0.30000000000000004: a rounded coordinate on the side 0.3 still counts as inside.
  EXPECT_TRUE(mlpgr::contains(mlpgr::BoxRegion{Vec2(0.1, 0.1), Vec2(0.3, 0.3)}, Vec2(0.1 * 3, 0.2)));
  EXPECT_FALSE(mlpgr::contains(r, Vec2(3.0 + 1e-9, 1.5)));
  EXPECT_FALSE(mlpgr::contains(r, Vec2(2.0, 0.999)));
}

TEST(CaseRegions, CircleAndEllipse) {
  const mlpgr::Region c = mlpgr::CircleRegion{Vec2(0.5, 0.5), 0.25};
  EXPECT_TRUE(mlpgr::contains(c, Vec2(0.5, 0.75)));  // on the circle
  EXPECT_TRUE(mlpgr::contains(c, Vec2(0.5 + 0.25 / std::sqrt(2.0), 0.5 + 0.25 / std::sqrt(2.0))));
  EXPECT_FALSE(mlpgr::contains(c, Vec2(0.5 + 0.18, 0.5 + 0.18)));  // radius 0.2546
  const mlpgr::Region e = mlpgr::EllipseRegion{Vec2(0.0, 0.0), Vec2(2.0, 1.0)};
  EXPECT_TRUE(mlpgr::contains(e, Vec2(2.0, 0.0)));
  EXPECT_TRUE(mlpgr::contains(e, Vec2(0.0, -1.0)));
  EXPECT_TRUE(mlpgr::contains(e, Vec2(1.4, 0.7)));   // 0.49 + 0.49 = 0.98
  EXPECT_FALSE(mlpgr::contains(e, Vec2(1.5, 0.7)));  // 0.5625 + 0.49 = 1.05
  EXPECT_FALSE(mlpgr::contains(e, Vec2(0.0, 1.01)));
}

TEST(CaseRegions, PolygonConcaveWithEdges) {
  // An L shape: the unit square minus its upper right quarter.
  const mlpgr::Region l =
      mlpgr::PolygonRegion{{Vec2(0, 0), Vec2(1, 0), Vec2(1, 0.5), Vec2(0.5, 0.5), Vec2(0.5, 1), Vec2(0, 1)}};
  EXPECT_TRUE(mlpgr::contains(l, Vec2(0.25, 0.25)));
  EXPECT_TRUE(mlpgr::contains(l, Vec2(0.75, 0.25)));
  EXPECT_TRUE(mlpgr::contains(l, Vec2(0.25, 0.75)));
  EXPECT_FALSE(mlpgr::contains(l, Vec2(0.75, 0.75)));  // the notch
  EXPECT_TRUE(mlpgr::contains(l, Vec2(0.75, 0.5)));    // on the notch's lower edge
  EXPECT_TRUE(mlpgr::contains(l, Vec2(0.5, 0.75)));    // on the notch's left edge
  EXPECT_TRUE(mlpgr::contains(l, Vec2(0.0, 0.3)));     // on the outer edge
  EXPECT_TRUE(mlpgr::contains(l, Vec2(1.0, 0.0)));     // a vertex
  EXPECT_FALSE(mlpgr::contains(l, Vec2(1.01, 0.25)));
  EXPECT_FALSE(mlpgr::contains(l, Vec2(-0.01, 0.5)));
  const mlpgr::Region tri = mlpgr::PolygonRegion{{Vec2(0, 0), Vec2(2, 0), Vec2(0, 2)}};
  EXPECT_TRUE(mlpgr::contains(tri, Vec2(1.0, 1.0)));  // on the hypotenuse
  EXPECT_FALSE(mlpgr::contains(tri, Vec2(1.01, 1.0)));
}

TEST(CaseRegions, SineLayerBelowAndAbove) {
  // y = 1 - 0.15 sin(2 pi x): at x = 0.25 the curve is at 0.85, at x = 0.75 at 1.15.
  const mlpgr::SineLayerRegion above{false, 1.0, -0.15, 1.0, 0.0};
  const mlpgr::SineLayerRegion below{true, 1.0, -0.15, 1.0, 0.0};
  EXPECT_TRUE(mlpgr::contains(above, Vec2(0.25, 0.86)));
  EXPECT_FALSE(mlpgr::contains(above, Vec2(0.25, 0.84)));
  EXPECT_TRUE(mlpgr::contains(above, Vec2(0.75, 1.15)));  // on the curve: both sides contain it
  EXPECT_TRUE(mlpgr::contains(below, Vec2(0.75, 1.15)));
  EXPECT_FALSE(mlpgr::contains(below, Vec2(0.75, 1.16)));
  // A phase of pi/2 turns the sine into a cosine: the curve at x = 0 is at 1 - 0.15.
  const mlpgr::SineLayerRegion shifted{true, 1.0, -0.15, 1.0, std::numbers::pi / 2};
  EXPECT_TRUE(mlpgr::contains(shifted, Vec2(0.0, 0.849)));
  EXPECT_FALSE(mlpgr::contains(shifted, Vec2(0.0, 0.851)));
}

TEST(CaseBuilderLattice, FluidLatticeMatchesTheBuiltFluidParticles) {
  CaseSpec spec = box_case(Vec2(1.0, 2.0), 0.125, BoundaryType::periodic, BoundaryType::slip);
  const auto points = mlpgr::fluid_lattice(spec);
  const auto p = mlpgr::build_particles(spec, 3);
  ASSERT_EQ(points.size(), kind_counts(p)[0]);
  for (std::size_t k = 0; k < points.size(); ++k) EXPECT_EQ(points[k], p.position[k]);
}

// Conforming layout (case.hpp): the boundary of a circle or sine_layer entry is a row of particles.
double min_fluid_gap(const mlpgr::ParticleSet& p, const mlpgr::Domain& domain) {
  double best = 1e300;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::fluid) continue;
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      if (p.kind[j] != Kind::fluid) continue;
      best = std::min(best, domain.delta(p.position[i], p.position[j]).norm());
    }
  }
  return best;
}

TEST(CaseBuilderConforming, CircleBoundaryIsARingOfTheDenserFluid) {
  const double dx = 1.0 / 32.0, radius = 0.25;
  const Vec2 centre(0.5, 0.5);
  CaseSpec spec = box_case(Vec2(1.0, 1.0), dx, BoundaryType::no_slip, BoundaryType::no_slip);
  // Fluid 1 (density 2) outside, fluid 0 (density 1) in the circle: the ring belongs to fluid 1.
  spec.fill = {{1, mlpgr::BoxRegion{Vec2(0.0, 0.0), Vec2(1.0, 1.0)}, Vec2(0.0, 0.0), std::nullopt},
               {0, mlpgr::CircleRegion{centre, radius}, Vec2(0.0, 0.0), std::nullopt}};
  spec.layout = mlpgr::ParticleLayout::conforming;
  const auto p = mlpgr::build_particles(spec, 3);
  int on_circle = 0;
  std::size_t inside = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::fluid) continue;
    const double r = (p.position[i] - centre).norm();
    if (std::abs(r - radius) < kExact) {
      ++on_circle;
      EXPECT_EQ(p.phase[i], 1) << "boundary particle at r = " << r;
    } else {
      EXPECT_EQ(p.phase[i], r < radius ? 0 : 1) << "at r = " << r;
    }
    if (p.phase[i] == 0) ++inside;
  }
  // round(2 pi R / dx) = round(50.27) points on the circle.
  EXPECT_EQ(on_circle, 50);
  // The inner fluid has one particle per dx^2 of the disc less the boundary's half ring:
  // pi R^2 / dx^2 - pi R / dx = 201.1 - 25.1 = 176, within the lattice's count error on the
  // inner disc of radius 4.5 dx (a few points) and well under one ring (>= 31 points).
  EXPECT_NEAR(static_cast<double>(inside), std::numbers::pi * (radius * radius / (dx * dx) - radius / dx), 10.0);
  // Where the rings meet the lattice, no two particles closer than half a spacing.
  EXPECT_GT(min_fluid_gap(p, spec.domain), 0.45 * dx);
}

TEST(CaseBuilderConforming, SineBoundaryIsARowOnTheCurve) {
  const double dx = 1.0 / 32.0, amplitude = 0.01;
  CaseSpec spec = box_case(Vec2(1.0, 1.0), dx, BoundaryType::periodic, BoundaryType::slip);
  spec.fluids = {{"lower", 1.0, 0.1}, {"upper", 1.0, 0.1}};  // a tie: the lower index carries the row
  mlpgr::SineLayerRegion sine;
  sine.below = false;
  sine.mean = 0.5;
  sine.amplitude = amplitude;
  sine.wavelength = 1.0;
  spec.fill = {{0, mlpgr::BoxRegion{Vec2(0.0, 0.0), Vec2(1.0, 1.0)}, Vec2(0.0, 0.0), std::nullopt},
               {1, sine, Vec2(0.0, 0.0), std::nullopt}};
  spec.layout = mlpgr::ParticleLayout::conforming;
  const auto p = mlpgr::build_particles(spec, 3);
  int on_curve = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::fluid) continue;
    const Vec2& x = p.position[i];
    const double curve = 0.5 + amplitude * std::sin(2.0 * std::numbers::pi * x.x());
    if (std::abs(x.y() - curve) < 1e-12) {
      ++on_curve;
      EXPECT_EQ(p.phase[i], 0);
    } else {
      EXPECT_EQ(p.phase[i], x.y() > curve ? 1 : 0) << "at " << x.transpose();
    }
  }
  EXPECT_EQ(on_curve, 32);  // one per column
  // Same particle count as the lattice, columns intact, rows squeezed by at most A / w.
  CaseSpec plain = spec;
  plain.layout = mlpgr::ParticleLayout::lattice;
  EXPECT_EQ(mlpgr::build_particles(plain, 3).size(), p.size());
  EXPECT_GT(min_fluid_gap(p, spec.domain), 0.85 * dx);
}

TEST(CaseBuilderConforming, BoxSidesGoToTheDenserFluid) {
  // The square droplet's layout at 20 per edge: droplet [1,3]^2 (fluid 0, lighter) in [0,4]^2.
  const double dx = 0.2;
  CaseSpec spec = box_case(Vec2(4.0, 4.0), dx, BoundaryType::no_slip, BoundaryType::no_slip);
  spec.fill = {{1, mlpgr::BoxRegion{Vec2(0.0, 0.0), Vec2(4.0, 4.0)}, Vec2(0.0, 0.0), std::nullopt},
               {0, mlpgr::BoxRegion{Vec2(1.0, 1.0), Vec2(3.0, 3.0)}, Vec2(0.0, 0.0), std::nullopt}};
  spec.layout = mlpgr::ParticleLayout::conforming;
  const auto p = mlpgr::build_particles(spec, 3);
  std::size_t droplet = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::fluid) continue;
    const Vec2& x = p.position[i];
    const bool strictly_inside = x.x() > 1.0 + 1e-9 && x.x() < 3.0 - 1e-9 && x.y() > 1.0 + 1e-9 && x.y() < 3.0 - 1e-9;
    EXPECT_EQ(p.phase[i], strictly_inside ? 0 : 1) << "at " << x.transpose();
    if (p.phase[i] == 0) ++droplet;
  }
  EXPECT_EQ(droplet, 9u * 9u);  // the lattice keeps 11 x 11 points on [1,3]^2, the sides go outside
}

TEST(CaseBuilderConforming, BandsThatReachAWallAreInputErrors) {
  const double dx = 1.0 / 32.0;
  CaseSpec spec = box_case(Vec2(1.0, 1.0), dx, BoundaryType::no_slip, BoundaryType::no_slip);
  spec.fill = {{1, mlpgr::BoxRegion{Vec2(0.0, 0.0), Vec2(1.0, 1.0)}, Vec2(0.0, 0.0), std::nullopt},
               {0, mlpgr::CircleRegion{Vec2(0.5, 0.2), 0.15}, Vec2(0.0, 0.0), std::nullopt}};
  spec.layout = mlpgr::ParticleLayout::conforming;
  EXPECT_THROW(mlpgr::build_particles(spec, 3), mlpgr::InputError);
  spec.fill[1].region = mlpgr::CircleRegion{Vec2(0.5, 0.5), 0.1};  // radius < 4.5 dx
  EXPECT_THROW(mlpgr::build_particles(spec, 3), mlpgr::InputError);
}

}  // namespace
