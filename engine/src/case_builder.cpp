// The case builder (issue 4, part 2): the initial lattice of a case, filled in painter's order, with
// wall and dummy particles on the walled sides. See mlpgr/case.hpp for the layout it produces.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <string>

#include "mlpgr/case.hpp"
#include "mlpgr/errors.hpp"

namespace mlpgr {

namespace {

// Boundary points count as inside. Lattice coordinates are computed as min + L i / N, which is exact
// whenever the true value is representable, so a relative slack of 1e-12 only absorbs the rounding of
// region parameters (e.g. 0.1 * 30) and never moves a point that is a fraction of dx away.
constexpr double kSlack = 1e-12;

/// The slack of a box's sides on axis a.
double box_slack(const BoxRegion& b, int a) {
  return kSlack * std::max({std::abs(b.min[a]), std::abs(b.max[a]), b.max[a] - b.min[a]});
}

struct Inside {
  const Vec2& x;

  bool operator()(const BoxRegion& b) const {
    for (int a = 0; a < 2; ++a) {
      const double tol = box_slack(b, a);
      if (x[a] < b.min[a] - tol || x[a] > b.max[a] + tol) return false;
    }
    return true;
  }

  bool operator()(const CircleRegion& c) const {
    const double r = c.radius + kSlack * std::max(c.radius, c.center.cwiseAbs().maxCoeff());
    return (x - c.center).squaredNorm() <= r * r;
  }

  bool operator()(const EllipseRegion& e) const {
    const Vec2 d = x - e.center;
    const double q = d.x() * d.x() / (e.semi_axes.x() * e.semi_axes.x()) +
                     d.y() * d.y() / (e.semi_axes.y() * e.semi_axes.y());
    const double scale = 1.0 + e.center.cwiseAbs().maxCoeff() / e.semi_axes.cwiseAbs().minCoeff();
    return q <= 1.0 + 2.0 * kSlack * scale;
  }

  // Even-odd (crossing number) rule; points on an edge are inside.
  bool operator()(const PolygonRegion& p) const {
    const std::size_t n = p.points.size();
    if (n < 3) return false;
    double scale = 0.0;
    for (const Vec2& v : p.points) scale = std::max(scale, v.cwiseAbs().maxCoeff());
    const double tol = kSlack * std::max(scale, 1e-300);
    bool inside = false;
    for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
      const Vec2& a = p.points[j];
      const Vec2& b = p.points[i];
      const Vec2 ab = b - a;
      const double len = ab.norm();
      const double cross = ab.x() * (x.y() - a.y()) - ab.y() * (x.x() - a.x());
      const double along = ab.dot(x - a);
      if (std::abs(cross) <= tol * std::max(len, tol) && along >= -tol * len &&
          along <= len * len + tol * len) {
        return true;  // on the edge a-b
      }
      if ((a.y() > x.y()) != (b.y() > x.y())) {
        const double x_cross = a.x() + (x.y() - a.y()) * ab.x() / ab.y();
        if (x.x() < x_cross) inside = !inside;
      }
    }
    return inside;
  }

  bool operator()(const SineLayerRegion& s) const {
    const double y = s.mean + s.amplitude * std::sin(2.0 * std::numbers::pi * x.x() / s.wavelength + s.phase);
    const double tol = kSlack * (std::abs(s.mean) + std::abs(s.amplitude) + std::abs(x.y()));
    return s.below ? x.y() <= y + tol : x.y() >= y - tol;
  }
};

std::string format_point(const Vec2& x) {
  std::ostringstream out;
  out.precision(10);
  out << "(" << x.x() << ", " << x.y() << ")";
  return out.str();
}

// One axis of the lattice: walled axes hold points min + L i / N for i in [-layers, N + layers]
// (0 and N on the walls), periodic axes min + L (2 i + 1) / (2 N) for i in [0, N).
struct Axis {
  bool periodic = false;
  int n = 0;
  double min = 0.0, length = 0.0;

  [[nodiscard]] double coordinate(int i) const {
    return periodic ? min + length * (2.0 * i + 1.0) / (2.0 * n) : min + length * i / n;
  }
  [[nodiscard]] int first(int layers) const { return periodic ? 0 : -layers; }
  [[nodiscard]] int last(int layers) const { return periodic ? n - 1 : n + layers; }
  [[nodiscard]] bool outside(int i) const { return !periodic && (i < 0 || i > n); }
  [[nodiscard]] bool on_wall(int i) const { return !periodic && (i == 0 || i == n); }
  // Fluid index range along the axis and the fluid column of a (possibly outside) index.
  [[nodiscard]] int fluid_first() const { return periodic ? 0 : 1; }
  [[nodiscard]] int fluid_last() const { return n - 1; }
  [[nodiscard]] int fluid_count() const { return fluid_last() - fluid_first() + 1; }
  [[nodiscard]] int fluid_column(int i) const {
    return std::clamp(i, fluid_first(), fluid_last()) - fluid_first();
  }
};

std::array<Axis, 2> make_axes(const CaseSpec& spec) {
  const auto n = lattice_intervals(spec);
  const bool periodic_x = spec.boundaries.left == BoundaryType::periodic;
  const bool periodic_y = spec.boundaries.bottom == BoundaryType::periodic;
  if (periodic_x != (spec.boundaries.right == BoundaryType::periodic)) {
    throw InputError("case: the left and right boundaries must both be periodic or neither");
  }
  if (periodic_y != (spec.boundaries.top == BoundaryType::periodic)) {
    throw InputError("case: the bottom and top boundaries must both be periodic or neither");
  }
  if (spec.domain.periodic_x != periodic_x || spec.domain.periodic_y != periodic_y) {
    throw InputError("case: Domain periodic flags disagree with the boundary types");
  }
  std::array<Axis, 2> axes;
  for (int a = 0; a < 2; ++a) {
    axes[a].periodic = a == 0 ? periodic_x : periodic_y;
    axes[a].n = n[a];
    axes[a].min = spec.domain.min[a];
    axes[a].length = spec.domain.max[a] - spec.domain.min[a];
    if (axes[a].fluid_count() < 1) {
      throw InputError(std::string("case: no fluid lattice point fits between the walls on the ") +
                       (a == 0 ? "x" : "y") + " axis (L / dx = " + std::to_string(n[a]) + ")");
    }
  }
  return axes;
}

void check_fill(const CaseSpec& spec) {
  if (spec.fluids.empty()) throw InputError("case: no fluid is defined");
  if (spec.fluids.size() > 256) throw InputError("case: more than 256 fluids");
  if (spec.fill.empty()) throw InputError("case: the fill list is empty");
  for (std::size_t k = 0; k < spec.fill.size(); ++k) {
    const int f = spec.fill[k].fluid;
    if (f < 0 || f >= static_cast<int>(spec.fluids.size())) {
      throw InputError("case: fill entry " + std::to_string(k) + " names fluid index " + std::to_string(f) +
                       ", but only " + std::to_string(spec.fluids.size()) + " fluids are defined");
    }
  }
}

}  // namespace

bool contains(const Region& region, const Vec2& x) { return std::visit(Inside{x}, region); }

std::array<int, 2> lattice_intervals(const CaseSpec& spec) {
  const double dx = spec.spacing;
  if (!(dx > 0.0) || !std::isfinite(dx)) throw InputError("case: the particle spacing must be > 0");
  std::array<int, 2> n{};
  for (int a = 0; a < 2; ++a) {
    const double length = spec.domain.max[a] - spec.domain.min[a];
    if (!(length > 0.0) || !std::isfinite(length)) {
      throw InputError(std::string("case: the domain is empty along ") + (a == 0 ? "x" : "y"));
    }
    const double ratio = length / dx;
    if (ratio > 1e8)
      throw InputError("case: the particle spacing is too small for the domain (L / dx > 1e8)");
    const double rounded = std::round(ratio);
    if (rounded < 1.0 || std::abs(ratio - rounded) > lattice_tolerance) {
      std::ostringstream out;
      out.precision(12);
      out << "case: the spacing " << dx << " does not divide the domain length " << length << " along "
          << (a == 0 ? "x" : "y") << " (L / dx = " << ratio << ")";
      throw InputError(out.str());
    }
    n[a] = static_cast<int>(rounded);
  }
  return n;
}

int fill_entry_at(const CaseSpec& spec, const Vec2& x) {
  for (int k = static_cast<int>(spec.fill.size()) - 1; k >= 0; --k) {
    if (contains(spec.fill[k].region, x)) return k;
  }
  return -1;
}

Vec2 fill_velocity(const FillEntry& entry, const Vec2& x) {
  Vec2 u = entry.velocity;
  if (entry.taylor_green) {
    const TaylorGreenVelocity& tg = *entry.taylor_green;
    const double k = 2.0 * std::numbers::pi / tg.wavelength;
    const Vec2 d = x - tg.origin;
    u.x() += tg.amplitude * std::sin(k * d.x()) * std::cos(k * d.y());
    u.y() -= tg.amplitude * std::cos(k * d.x()) * std::sin(k * d.y());
  }
  return u;
}

namespace {

/// A fluid particle of the initial state before it is added: position, fluid and fill entry.
struct FluidPoint {
  Vec2 x;
  int fluid = 0;
  int entry = 0;
};

/// The fill entry that gives x its fluid when entry k's region is left out: the last entry after k
/// containing x, else the last one before k.
int entry_without(const CaseSpec& spec, const Vec2& x, int k) {
  for (int e = static_cast<int>(spec.fill.size()) - 1; e > k; --e) {
    if (contains(spec.fill[e].region, x)) return e;
  }
  for (int e = k - 1; e >= 0; --e) {
    if (contains(spec.fill[e].region, x)) return e;
  }
  return -1;
}

/// The fluid whose particles carry the interface between fluids a and b: the denser, the lower index
/// on a tie (interface.hpp).
int layer_fluid(const CaseSpec& spec, int a, int b) {
  const double ra = spec.fluids[a].density, rb = spec.fluids[b].density;
  if (ra != rb) return ra > rb ? a : b;
  return std::min(a, b);
}

/// A particle at x on the boundary of entry k (or on its inside/outside): its fluid and entry.
FluidPoint classify(const CaseSpec& spec, const Vec2& x, int k, int side) {
  const int later = entry_without(spec, x, k);
  if (later > k) return {x, spec.fill[later].fluid, later};
  const int inside = spec.fill[k].fluid;
  if (side < 0) return {x, inside, k};
  if (later < 0) {
    throw InputError("case: conforming layout: the point " + format_point(x) + " next to fill entry " +
                     std::to_string(k) + " lies in no other fill region");
  }
  if (side > 0) return {x, spec.fill[later].fluid, later};
  const int outside = spec.fill[later].fluid;
  const int f = layer_fluid(spec, inside, outside);
  return {x, f, f == inside ? k : later};
}

/// True when x (inside the box) lies on one of its sides, within the builder's slack.
bool on_box_boundary(const BoxRegion& b, const Vec2& x) {
  for (int a = 0; a < 2; ++a) {
    const double tol = box_slack(b, a);
    if (std::abs(x[a] - b.min[a]) <= tol || std::abs(x[a] - b.max[a]) <= tol) return true;
  }
  return false;
}

/// Rows of a sine_layer entry resolved by a vertical shift; see build_particles in case.hpp.
void conform_sine(const CaseSpec& spec, const std::array<Axis, 2>& axes, int k, const SineLayerRegion& s,
                  std::vector<FluidPoint>& points) {
  const Axis& ay = axes[1];
  if (ay.periodic) throw InputError("case: conforming layout: a sine_layer needs walls at the bottom and top");
  const double dx = spec.spacing;
  int row = ay.fluid_first();
  for (int j = ay.fluid_first(); j <= ay.fluid_last(); ++j) {
    if (std::abs(ay.coordinate(j) - s.mean) < std::abs(ay.coordinate(row) - s.mean)) row = j;
  }
  const double y0 = ay.coordinate(row);
  const double lift = std::abs(s.mean - y0) + std::abs(s.amplitude);
  const double room = 0.75 * std::min(y0 - ay.coordinate(ay.fluid_first()), ay.coordinate(ay.fluid_last()) - y0);
  const double w = std::min(room, std::max(4.0 * lift, 4.0 * dx));
  if (!(w >= 2.0 * lift) || !(w > dx)) {
    throw InputError("case: conforming layout: the sine_layer of fill entry " + std::to_string(k) +
                     " (mean " + std::to_string(s.mean) + ", amplitude " + std::to_string(s.amplitude) +
                     ") is too close to the bottom or top wall to be resolved");
  }
  const double wave = 2.0 * std::numbers::pi / s.wavelength;
  for (FluidPoint& p : points) {
    const double d = p.x.y() - y0;
    if (std::abs(d) >= w) continue;
    const double tau = 1.0 - std::abs(d) / w;
    const Vec2 x(p.x.x(), p.x.y() + (s.mean - y0 + s.amplitude * std::sin(wave * p.x.x() + s.phase)) * tau);
    const bool on_row = std::abs(d) < 1e-6 * dx;
    const int side = on_row ? 0 : ((d < 0.0) == s.below ? -1 : 1);
    p = classify(spec, x, k, side);
  }
}

/// Rings about a circle entry; see build_particles in case.hpp.
void conform_circle(const CaseSpec& spec, const std::array<Axis, 2>& axes, int k, const CircleRegion& c,
                    std::vector<FluidPoint>& points) {
  const double dx = spec.spacing;
  constexpr int rings = 3;
  const double band = (rings + 0.5) * dx;
  if (c.radius < band + dx) {
    throw InputError("case: conforming layout: the circle of fill entry " + std::to_string(k) +
                     " needs a radius of at least " + std::to_string(band + dx) + " (4.5 spacings)");
  }
  // The band must stay inside the fluid region on walled axes (fluid points are >= dx from a wall).
  for (int a = 0; a < 2; ++a) {
    if (axes[a].periodic) continue;
    const double lo = axes[a].min + 0.5 * dx, hi = axes[a].min + axes[a].length - 0.5 * dx;
    if (c.center[a] - c.radius - band < lo || c.center[a] + c.radius + band > hi) {
      throw InputError("case: conforming layout: the circle of fill entry " + std::to_string(k) +
                       " comes within 4 spacings of a wall");
    }
  }
  std::erase_if(points, [&](const FluidPoint& p) {
    return std::abs(spec.domain.delta(c.center, p.x).norm() - c.radius) < band;
  });
  for (int ring = -rings; ring <= rings; ++ring) {
    const double r = c.radius + ring * dx;
    const int n = std::max(1, static_cast<int>(std::lround(2.0 * std::numbers::pi * r / dx)));
    const double offset = (ring & 1) != 0 ? 0.5 : 0.0;
    for (int i = 0; i < n; ++i) {
      const double theta = 2.0 * std::numbers::pi * (i + offset) / n;
      const Vec2 x = spec.domain.wrap(c.center + r * Vec2(std::cos(theta), std::sin(theta)));
      points.push_back(classify(spec, x, k, ring < 0 ? -1 : (ring > 0 ? 1 : 0)));
    }
  }
}

}  // namespace

std::vector<Vec2> fluid_lattice(const CaseSpec& spec) {
  const auto axes = make_axes(spec);
  std::vector<Vec2> points;
  points.reserve(static_cast<std::size_t>(axes[0].fluid_count()) * axes[1].fluid_count());
  for (int j = axes[1].fluid_first(); j <= axes[1].fluid_last(); ++j) {
    for (int i = axes[0].fluid_first(); i <= axes[0].fluid_last(); ++i) {
      points.emplace_back(axes[0].coordinate(i), axes[1].coordinate(j));
    }
  }
  return points;
}

ParticleSet build_particles(const CaseSpec& spec, int dummy_layers) {
  if (dummy_layers < 0) throw InputError("build_particles: dummy_layers must be >= 0");
  check_fill(spec);
  const auto axes = make_axes(spec);
  const Axis& ax = axes[0];
  const Axis& ay = axes[1];

  ParticleSet particles;
  // Fluid points; their phases are kept in a grid for the wall fallback below.
  std::vector<std::uint8_t> fluid_phase;
  fluid_phase.reserve(static_cast<std::size_t>(ax.fluid_count()) * ay.fluid_count());
  std::vector<FluidPoint> fluid;
  fluid.reserve(fluid_phase.capacity());
  for (int j = ay.fluid_first(); j <= ay.fluid_last(); ++j) {
    for (int i = ax.fluid_first(); i <= ax.fluid_last(); ++i) {
      const Vec2 x(ax.coordinate(i), ay.coordinate(j));
      const int k = fill_entry_at(spec, x);
      if (k < 0) {
        throw InputError("case: the lattice point " + format_point(x) +
                         " lies in no fill region; the fill must cover the domain");
      }
      const auto phase = static_cast<std::uint8_t>(spec.fill[k].fluid);
      fluid.push_back({x, spec.fill[k].fluid, k});
      fluid_phase.push_back(phase);
    }
  }
  if (spec.layout == ParticleLayout::conforming) {
    for (int k = 1; k < static_cast<int>(spec.fill.size()); ++k) {
      if (const auto* box = std::get_if<BoxRegion>(&spec.fill[k].region)) {
        // Lattice points on a box's sides are already on the boundary: they go to the layer fluid.
        for (FluidPoint& p : fluid) {
          if (p.entry != k || !on_box_boundary(*box, p.x)) continue;
          p = classify(spec, p.x, k, 0);
        }
      } else if (const auto* sine = std::get_if<SineLayerRegion>(&spec.fill[k].region)) {
        conform_sine(spec, axes, k, *sine, fluid);
      } else if (const auto* circle = std::get_if<CircleRegion>(&spec.fill[k].region)) {
        conform_circle(spec, axes, k, *circle, fluid);
      }
    }
  }
  // Ids in the order of addition (ParticleSet::add would scan every id for each new one).
  std::int64_t next_id = particles.next_id();
  for (const FluidPoint& p : fluid) {
    particles.add(p.x, fill_velocity(spec.fill[p.entry], p.x), static_cast<std::uint8_t>(p.fluid), Kind::fluid,
                  next_id++);
  }

  // Wall points, then dummy points, on the extended lattice.
  for (Kind wanted : {Kind::wall, Kind::dummy}) {
    for (int j = ay.first(dummy_layers); j <= ay.last(dummy_layers); ++j) {
      for (int i = ax.first(dummy_layers); i <= ax.last(dummy_layers); ++i) {
        const bool outside = ax.outside(i) || ay.outside(j);
        const bool wall = !outside && (ax.on_wall(i) || ay.on_wall(j));
        if (!(wanted == Kind::dummy ? outside : wall)) continue;
        const Vec2 x(ax.coordinate(i), ay.coordinate(j));
        const Vec2 nearest = x.cwiseMax(spec.domain.min).cwiseMin(spec.domain.max);
        const int k = fill_entry_at(spec, nearest);
        const std::uint8_t phase =
            k >= 0 ? static_cast<std::uint8_t>(spec.fill[k].fluid)
                   : fluid_phase[static_cast<std::size_t>(ay.fluid_column(j)) * ax.fluid_count() +
                                 ax.fluid_column(i)];
        particles.add(x, Vec2::Zero(), phase, wanted, next_id++);
      }
    }
  }
  return particles;
}

int dummy_layers_for(const MethodOptions& method) {
  // The small slack keeps 2.0000000001 (a rounded 2) at 2 layers.
  return std::max(0, static_cast<int>(std::ceil(method.support_radius - 1e-9)));
}

}  // namespace mlpgr
