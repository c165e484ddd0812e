// Fluid metrics of mlpgr-postproc (`metrics`, ../shared/spec/interfaces.md §1.2): circularity from the
// reconstructed interface perimeter (analysis.hpp: 0.5 contour of the Shepard-smoothed colour function)
// against exact shapes, and the command line on a synthetic run of a translated circle with known area,
// centroid, velocity and max speed; bad run directories give exit 2.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "analysis.hpp"
#include "synthetic_run.hpp"

namespace {

using mlpgr::Kind;
using mlpgr::Vec2;

/// Square lattice (i + 1/2) dx over [0, 1]^2; phase 0 where inside(x), else phase 1; velocity u everywhere
/// for phase 0 and zero for phase 1, except one phase-1 particle moving at `fast`.
template <class Inside>
mlpgr::State lattice(double dx, Inside inside, Vec2 u, double time, std::int64_t step, Vec2 shift = Vec2::Zero(),
                     double fast = 0.0) {
  auto s = synth::make_state(time, step);
  const int n = static_cast<int>(std::lround(1.0 / dx));
  bool fast_done = false;
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const Vec2 x{(i + 0.5) * dx, (j + 0.5) * dx};
      const bool in = inside(x - shift);
      Vec2 v = in ? u : Vec2::Zero();
      if (!in && !fast_done && fast > 0.0) {
        v = Vec2{0.0, fast};
        fast_done = true;
      }
      s.particles.add(x, v, in ? 0 : 1, Kind::fluid);
    }
  }
  synth::finish(s);
  return s;
}

double circularity_of(const mlpgr::State& s, double dx) {
  std::vector<double> in(s.particles.size());
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = s.particles.phase[i] == 0 ? 1.0 : 0.0;
  const double area = static_cast<double>(std::count(in.begin(), in.end(), 1.0)) * dx * dx;
  const double p = mlpgr::postproc::region_perimeter(s.particles.position, in, dx);
  return 2.0 * std::sqrt(std::numbers::pi * area) / p;
}

TEST(Circularity, LatticeCircleIsOne) {
  // Issue 5 item 2: a lattice-filled circle of radius 0.25 at dx = 1/80 gives 1 within 0.3 %. Several
  // centre offsets relative to the lattice, so the result is not a lucky alignment.
  const double dx = 1.0 / 80.0;
  double worst = 0.0;
  for (const double off : {0.0, 0.3, 0.5, 0.77}) {
    const Vec2 c{0.5 + off * dx, 0.5 + 0.61 * off * dx};
    const auto s = lattice(dx, [&](const Vec2& x) { return (x - c).norm() < 0.25; }, Vec2::Zero(), 0.0, 0);
    const double circ = circularity_of(s, dx);
    std::cout << "offset " << off << ": circularity " << circ << "\n";
    worst = std::max(worst, std::abs(circ - 1.0));
  }
  EXPECT_LT(worst, 3e-3);
}

TEST(Circularity, EllipseGivesItsExactValue) {
  // Ellipse a = 0.3, b = 0.15 (aspect 2): exact circularity 2 pi sqrt(a b) / P with the perimeter
  // P = integral of sqrt(a^2 sin^2 + b^2 cos^2) over [0, 2 pi] (trapezoid rule, spectrally accurate for a
  // periodic integrand). Issue 5 item 2: within 0.5 %.
  const double a = 0.3, b = 0.15, dx = 1.0 / 80.0;
  double perimeter = 0.0;
  const int m = 20000;
  for (int k = 0; k < m; ++k) {
    const double t = 2.0 * std::numbers::pi * k / m;
    perimeter += std::hypot(a * std::sin(t), b * std::cos(t)) * 2.0 * std::numbers::pi / m;
  }
  const double exact = 2.0 * std::numbers::pi * std::sqrt(a * b) / perimeter;
  for (const double angle : {0.0, 0.5}) {
    const double ca = std::cos(angle), sa = std::sin(angle);
    const auto s = lattice(
        dx,
        [&](const Vec2& x) {
          const Vec2 d = x - Vec2{0.5, 0.5};
          const double u = ca * d.x() + sa * d.y(), v = -sa * d.x() + ca * d.y();
          return (u / a) * (u / a) + (v / b) * (v / b) < 1.0;
        },
        Vec2::Zero(), 0.0, 0);
    const double circ = circularity_of(s, dx);
    std::cout << "angle " << angle << ": circularity " << circ << ", exact " << exact << "\n";
    EXPECT_NEAR(circ / exact, 1.0, 5e-3);
  }
}

TEST(Circularity, CanFail) {
  // A square of side 0.4 is not a circle: circularity 2 sqrt(pi) / 4 = 0.886.
  const double dx = 1.0 / 80.0;
  const auto s = lattice(
      dx, [](const Vec2& x) { return std::abs(x.x() - 0.5) < 0.2 && std::abs(x.y() - 0.5) < 0.2; }, Vec2::Zero(), 0.0,
      0);
  // The smoothed contour rounds the corners over a few dx (4 corners x (2 - pi/2) x ~2 dx shorten the
  // perimeter by ~3 %), so expect 0.886 within 4 %, and clearly below the circle's 1.
  const double c = circularity_of(s, dx);
  std::cout << "square: circularity " << c << "\n";
  EXPECT_NEAR(c, std::sqrt(std::numbers::pi) / 2.0, 0.04);
  EXPECT_LT(c, 0.93);
}

TEST(MetricsCli, TranslatedCircle) {
  // A circle of radius 0.2 moving with u = (0.1, 0.3): snapshots at t = 0, 0.1, 0.2 translated by u t.
  // Known answers: area = count dx^2, centroid = the lattice mean (close to the centre + u t), velocity = u
  // exactly (every particle of the fluid carries u), max_speed = the one fast particle (2.0).
  synth::TempDir tmp("metrics");
  const double dx = 1.0 / 64.0;
  synth::write_case(tmp.path, "bubble", {"liquid", "gas"}, dx);
  const Vec2 u{0.1, 0.3};
  std::vector<Vec2> centroids;
  std::vector<double> areas;
  for (int k = 0; k < 3; ++k) {
    const double t = 0.1 * k;
    const Vec2 c = Vec2{0.4, 0.4} + u * t;
    const auto s = lattice(dx, [&](const Vec2& x) { return (x - c).norm() < 0.2; }, u, t, 10 * k, Vec2::Zero(), 2.0);
    synth::write_snap(tmp.path, s);
    Vec2 sum = Vec2::Zero();
    int n = 0;
    for (std::size_t i = 0; i < s.particles.size(); ++i) {
      if (s.particles.phase[i] == 0) {
        sum += s.particles.position[i];
        ++n;
      }
    }
    centroids.push_back(sum / n);
    areas.push_back(n * dx * dx);
  }
  std::string out;
  ASSERT_EQ(synth::run_command(synth::exe() + " metrics " + tmp.path.string() + " --fluid gas", &out), 0) << out;
  std::string header;
  const auto rows = synth::parse_csv(out, &header);
  EXPECT_EQ(header, "time,area,centroid_x,centroid_y,velocity_x,velocity_y,circularity,max_speed,from_interface");
  ASSERT_EQ(rows.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    const auto& r = rows[static_cast<std::size_t>(k)];
    EXPECT_NEAR(r[0], 0.1 * k, 1e-14);
    EXPECT_NEAR(r[1], areas[static_cast<std::size_t>(k)], 1e-12);
    // Lattice centroid vs exact centre: within dx / 10 (symmetric lattice sampling of a disk).
    EXPECT_NEAR(r[2], centroids[static_cast<std::size_t>(k)].x(), 1e-12);
    EXPECT_NEAR(r[3], centroids[static_cast<std::size_t>(k)].y(), 1e-12);
    EXPECT_NEAR(r[2], 0.4 + u.x() * 0.1 * k, 0.1 * dx);
    EXPECT_NEAR(r[3], 0.4 + u.y() * 0.1 * k, 0.1 * dx);
    EXPECT_NEAR(r[4], u.x(), 1e-14);
    EXPECT_NEAR(r[5], u.y(), 1e-14);
    // Radius 0.2 at dx = 1/64 (12.8 dx): the circle test above gives 0.3 % at 20 dx; allow 0.5 % here.
    EXPECT_NEAR(r[6], 1.0, 5e-3);
    EXPECT_DOUBLE_EQ(r[7], 2.0);
    EXPECT_EQ(r[8], 0.0);  // no interface particle: particle volumes
  }
  // --out writes the same text to a file.
  const auto file = tmp.path / "m.csv";
  ASSERT_EQ(synth::run_command(synth::exe() + " metrics " + tmp.path.string() + " --fluid gas --out " + file.string()),
            0);
  std::ifstream f(file);
  std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_EQ(text, out);
}

TEST(MetricsCli, InterfaceParticlesCountHalf) {
  // A gas layer y < y_I under liquid, the interface row (liquid, flagged) at y_I = (m + 1/2) dx on the
  // lattice rows (j + 1/2) dx, u_y = y. Exact over the gas region [0, 1] x [0, y_I]: area y_I, mean
  // y and mean u_y both y_I / 2. With the interface row's half volumes the sums are the midpoint rule
  // with a half cell at the interface: area exact, the means off by dx / (8 (m + 1/2)) only. Counting
  // the gas particles alone would give area m dx and means m dx / 2 (off by dx / 2 and dx / 4).
  synth::TempDir tmp("metrics_half");
  const double dx = 1.0 / 40.0;
  const int n = 40, m = 17;
  const double y_i = (m + 0.5) * dx;
  synth::write_case(tmp.path, "layer", {"liquid", "gas"}, dx);
  auto s = synth::make_state(0.0, 0);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const Vec2 x{(i + 0.5) * dx, (j + 0.5) * dx};
      const std::size_t k = s.particles.add(x, Vec2{0.0, x.y()}, j < m ? 0 : 1, Kind::fluid);
      if (j == m) s.particles.flags[k] |= mlpgr::flag::interface;
    }
  }
  synth::finish(s);
  synth::write_snap(tmp.path, s);
  std::string out;
  ASSERT_EQ(synth::run_command(synth::exe() + " metrics " + tmp.path.string() + " --fluid gas", &out), 0) << out;
  const auto rows = synth::parse_csv(out);
  ASSERT_EQ(rows.size(), 1u);
  const double tol = dx / (8.0 * (m + 0.5)) * 1.0001;
  EXPECT_NEAR(rows[0][1], y_i, 1e-12);
  EXPECT_NEAR(rows[0][3], 0.5 * y_i, tol);
  EXPECT_NEAR(rows[0][5], 0.5 * y_i, tol);
  // The liquid above: area 1 - y_I, mean y (1 + y_I) / 2.
  ASSERT_EQ(synth::run_command(synth::exe() + " metrics " + tmp.path.string() + " --fluid liquid", &out), 0) << out;
  const auto liquid = synth::parse_csv(out);
  ASSERT_EQ(liquid.size(), 1u);
  EXPECT_NEAR(liquid[0][1], 1.0 - y_i, 1e-12);
  EXPECT_NEAR(liquid[0][3], 0.5 * (1.0 + y_i), tol);
}

TEST(MetricsCli, BadInputs) {
  synth::TempDir tmp("metrics_bad");
  std::string out;
  // Missing directory.
  EXPECT_EQ(synth::run_command(synth::exe() + " metrics " + (tmp.path / "nope").string() + " --fluid gas", &out), 2);
  EXPECT_NE(out.find("not a run directory"), std::string::npos) << out;
  // No case.json.
  EXPECT_EQ(synth::run_command(synth::exe() + " metrics " + tmp.path.string() + " --fluid gas", &out), 2);
  EXPECT_NE(out.find("case.json"), std::string::npos) << out;
  // No snapshots.
  synth::write_case(tmp.path, "c", {"gas", "liquid"}, 0.1);
  EXPECT_EQ(synth::run_command(synth::exe() + " metrics " + tmp.path.string() + " --fluid gas", &out), 2);
  EXPECT_NE(out.find("no snapshot"), std::string::npos) << out;
  // Unknown fluid: the message lists the known ones.
  const auto s = lattice(0.1, [](const Vec2& x) { return x.x() < 0.5; }, Vec2::Zero(), 0.0, 0);
  synth::write_snap(tmp.path, s);
  EXPECT_EQ(synth::run_command(synth::exe() + " metrics " + tmp.path.string() + " --fluid water", &out), 2);
  EXPECT_NE(out.find("unknown fluid 'water'"), std::string::npos) << out;
  EXPECT_NE(out.find("gas, liquid"), std::string::npos) << out;
  // Damaged snapshot (truncated): exit 2 naming the file; --out is not created.
  const auto path = tmp.path / "snapshots" / mlpgr::store::step_file_name(0);
  std::filesystem::resize_file(path, std::filesystem::file_size(path) / 2);
  const auto file = tmp.path / "never.csv";
  EXPECT_EQ(synth::run_command(synth::exe() + " metrics " + tmp.path.string() + " --fluid gas --out " + file.string(),
                               &out),
            2);
  EXPECT_NE(out.find(path.string()), std::string::npos) << out;
  EXPECT_FALSE(std::filesystem::exists(file));
}

}  // namespace
