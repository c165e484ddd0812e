#pragma once
/// The quantities mlpgr-postproc extracts from one snapshot (../shared/spec/interfaces.md §1.2): fluid
/// metrics (area, centroid, mean velocity, circularity, max speed), the interface elevation at an abscissa,
/// per-particle interface geometry, interface extremes and field profiles along a segment. Pure functions
/// of the snapshot's particle arrays, so the tests can feed them synthetic particle sets.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mlpgr/geometry.hpp"
#include "store.hpp"

namespace mlpgr::postproc {

/// Quartic weight w(q) = 1 - 6 q^2 + 8 q^3 - 3 q^4 for q < 1, else 0 (the MLS weight of the engine,
/// mls.hpp), used for every smoothing and fit below.
double quartic_weight(double q);

/// Perimeter of the region occupied by the particles, each with the fraction in_region[j] (0 to 1) of
/// its cell inside, from a reconstructed interface: the 0.5 contour of the smoothed colour function
/// c(x) = sum_j w(|x - x_j| / h) I_j / sum_j w(|x - x_j| / h) (Shepard average of I_j = in_region[j]
/// over all `positions`, quartic weight, h = 3.75 spacing), traced by marching squares on a grid of step
/// spacing / 2 and summed segment by segment (Lorensen & Cline 1987 in 2-D; saddles resolved by the
/// cell-centre value). A point with no particle within h counts as outside. The 0.5 level of a
/// Shepard-smoothed lattice indicator of 0s and 1s sits half-way between the last particle inside and
/// the first outside, i.e. on the boundary of the particles' cells, and passes through particles of
/// fraction 1/2; curvature moves it inwards by O(h^2 kappa) (both measured in
/// tests/postproc/metrics.cpp).
double region_perimeter(std::span<const Vec2> positions, std::span<const double> in_region, double spacing);

/// The region of one fluid bounded by closed interface curves through its interface particles (the
/// sharp interface of the engine's interface.hpp passes through their centres): a bubble or a drop.
/// Built by interface_region below; `closed` false when the fluid's boundary is not made of closed
/// interface curves only (it touches a wall, the interface wraps around a periodic axis, or the
/// interface particles could not be chained), and then the other fields may hold what was built
/// before the failure and are not to be used.
struct InterfaceRegion {
  bool closed = false;
  std::vector<std::vector<Vec2>> loops;  ///< closed polygons, each with the fluid on its left
  double area = 0.0;                     ///< sum of the loops' signed (shoelace) areas
  Vec2 centroid{0.0, 0.0};               ///< first moments of the loops over `area`
  double perimeter = 0.0;                ///< total length of the loops
};

/// Chains the interface particles (fluid, flagged interface, every phase) into closed polygons:
/// interface particles closer than 0.3 spacing are first merged into their mean (pairs bunched along
/// the interface); each point's two curve neighbours are its nearest point and the nearest one seen
/// under more than 60 degrees from it (within 3 spacing), and every link must be mutual. Each loop is
/// oriented so that the fluid of `phase` lies on its left, by a vote of the non-interface fluid
/// particles within 1.5 spacing of its vertices. closed = false when a point has no two neighbours, a
/// link is not mutual, a loop has fewer than 4 points, or the summed area is not positive.
InterfaceRegion interface_region(const store::Snapshot& s, std::uint8_t phase, double spacing);

/// Mean velocity over the region inside `loops` (closed polygons, fluid on the left), the area
/// average of Hysing et al.'s U_c = int u dA / int 1 dA: strips of height spacing / 4 across the
/// region (even-odd rule on the loops' edges), each cut into cells of at most spacing / 4 at whose
/// centres the velocity is the Shepard average (quartic weight, radius 2 spacing) of the fluid
/// particles of `phase` and the interface particles. Cells with no such particle within reach are
/// left out. Returns (0, 0) when no cell has one.
Vec2 region_mean_velocity(const store::Snapshot& s, std::uint8_t phase, const std::vector<std::vector<Vec2>>& loops,
                          double spacing);

/// When the fluid is a region bounded by closed interface curves (interface_region, with an area
/// within 10 % of the particle volume below), area, centroid and circularity are those of the
/// polygons and the velocity is region_mean_velocity: the quantities of the region the sharp
/// interface encloses. Otherwise (open interfaces, walls, periodic wrap) every particle has the
/// lattice volume spacing^2, and an interface particle puts half of its volume in each fluid (the
/// interface passes through its centre); the others all of it in their own.
///
/// Why the polygons when they exist: the particles' volumes are not spacing^2 once the layout has
/// rings conforming to the interface, so the particle volume of a remeshed bubble changes at every
/// remeshing. On the Hysing bubble at dx = 1/40 (a snapshot every step to t = 1.15) each remeshing
/// moved the particle centroid by rms 1.8e-3 and the particle mean velocity by 2.0e-3, against
/// 2.3e-5 and 1.4e-4 for the polygons' centroid and the area-averaged velocity, which show no jump at
/// remeshings (no larger than between them).
struct FluidMetrics {
  double area = 0.0;        ///< polygon area, or (own particles + interface particles / 2) x spacing^2
  Vec2 centroid{0.0, 0.0};  ///< polygon centroid, or volume-weighted mean particle position
  Vec2 velocity{0.0, 0.0};  ///< region_mean_velocity, or volume-weighted mean particle velocity
  double circularity = 0.0; ///< 2 sqrt(pi area) / perimeter (polygon length, or region_perimeter)
  double max_speed = 0.0;   ///< largest |u| over all fluid particles of every phase
  bool from_interface = false;  ///< true: area, centroid, velocity, circularity from the polygons
};

/// Metrics of the fluid particles (kind fluid) of `phase` in snapshot `s`. Walls and dummies are ignored
/// everywhere (also in max_speed and in the colour function). Throws InputError when the snapshot has no
/// fluid particle of that phase.
FluidMetrics fluid_metrics(const store::Snapshot& s, std::uint8_t phase, double spacing);

/// Which particles of a snapshot are used as interface points: fluid particles flagged interface, of
/// phase `phase` (or of every phase when phase < 0).
std::vector<Vec2> interface_points(const store::Snapshot& s, int phase);

/// Interface elevation y at abscissa x, interpolated along the interface: the weighted least-squares
/// quadratic y(d) = a0 + a1 d + a2 d^2 in d = x_j - x through the interface points within radius
/// r = 2.5 spacing of x (quartic weight in |d| / r), evaluated at d = 0 (a0). The radius doubles (up to
/// 3 times) when fewer than 4 points fall inside. period > 0 wraps d to [-period/2, period/2).
/// Throws InputError when no fit is possible (no interface near x).
double interface_elevation(std::span<const Vec2> points, double x, double spacing, double period);

struct InterfaceRow {
  Vec2 position{0.0, 0.0};
  double curvature = 0.0;
  Vec2 normal{0.0, 0.0};
};

/// For every interface fluid particle: its curvature and unit normal from the engine's curve fit
/// (mlpgr/curvature.hpp, the seed's Appendix) over the other interface particles within 3.5 spacing.
/// The normal points from phase 0 towards the other phases (the side of the nearby particles with
/// phase != 0), and the curvature is positive when the interface bends around phase 0 (curvature.hpp's
/// convention with side = that normal). A failed fit gives curvature 0 and normal (0, 0).
std::vector<InterfaceRow> interface_rows(const store::Snapshot& s, double spacing, double period);

/// Lowest and highest y of the interface fluid particles (every phase). Throws InputError when the
/// snapshot has no interface particle.
std::pair<double, double> interface_extremes(const store::Snapshot& s);

enum class ProfileField { pressure, speed, velocity_x, velocity_y };
/// Parses "pressure", "speed", "velocity_x", "velocity_y"; InputError otherwise.
ProfileField parse_profile_field(const std::string& name);

struct ProfileSample {
  double s = 0.0;  ///< distance from the start of the segment
  Vec2 position{0.0, 0.0};
  double value = 0.0;  ///< NaN where no fluid particle lies within 2 spacing
};

/// `samples` equally spaced points from `from` to `to` (both included). At each, the phase is that of
/// the nearest fluid particle that is not an interface particle (the interface runs through the
/// interface layer's centres), or of the nearest fluid particle if none is within reach. Pressure: the value at the point of a linear weighted least-squares
/// fit (quartic weight, radius 2 spacing) over that phase's fluid particles (own-phase pressure) and
/// the other phase's interface particles (their pressure_other, when the snapshot has it), so a
/// pressure linear in each phase is sampled exactly up to walls and the interface; the Shepard
/// average where the fit is singular. Velocity fields: the Shepard average over the phase's
/// particles (speed: |averaged velocity|). Throws InputError if samples < 2.
std::vector<ProfileSample> sample_profile(const store::Snapshot& s, const Vec2& from, const Vec2& to, int samples,
                                          ProfileField field, double spacing, double period);

}  // namespace mlpgr::postproc
