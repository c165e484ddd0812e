// Interface subcommands of mlpgr-postproc (../shared/spec/interfaces.md §1.2) on a synthetic capillary-
// wave-like run: a sine interface y = 0.5 + A(t) cos(2 pi x), one layer of interface particles on the
// curve at 64 per wavelength (periodic in x), lattice particles of phase 0 ("lower") below and phase 1
// ("upper") above. Known answers: `amplitude` = A(t) cos(k X) (elevation interpolated along the
// interface), `extremes` = the lowest and highest interface particle, `interface` = the curve's
// curvature and normal.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "synthetic_run.hpp"

namespace {

using mlpgr::Kind;
using mlpgr::Vec2;

constexpr double dx = 1.0 / 64.0;
constexpr double k = 2.0 * std::numbers::pi;

mlpgr::State sine_state(double a, double t, std::int64_t step, std::vector<Vec2>* iface = nullptr) {
  auto s = synth::make_state(t, step);
  for (int i = 0; i < 64; ++i) {
    const double x = (i + 0.5) * dx;
    const auto id = s.particles.add(Vec2{x, 0.5 + a * std::cos(k * x)}, Vec2::Zero(), 0, Kind::fluid);
    s.particles.flags[id] = mlpgr::flag::interface;
    if (iface) iface->push_back(s.particles.position[id]);
  }
  for (int j = 0; j < 64; ++j) {
    for (int i = 0; i < 64; ++i) {
      const Vec2 x{(i + 0.5) * dx, (j + 0.5) * dx};
      const double d = x.y() - (0.5 + a * std::cos(k * x.x()));
      if (std::abs(d) < 0.5 * dx) continue;
      s.particles.add(x, Vec2::Zero(), d < 0 ? 0 : 1, Kind::fluid);
    }
  }
  synth::finish(s);
  return s;
}

const std::vector<double> times = {0.0, 0.1, 0.2, 0.3};
double amp(double t) { return 0.05 * std::cos(6.0 * t); }

struct SineRun {
  synth::TempDir tmp{"sine"};
  std::vector<std::vector<Vec2>> iface;
  SineRun() {
    synth::write_case(tmp.path, "capwave", {"upper", "lower"}, dx, 1.0, 1.0, true);
    iface.resize(times.size());
    for (std::size_t n = 0; n < times.size(); ++n) {
      synth::write_snap(tmp.path, sine_state(amp(times[n]), times[n], static_cast<std::int64_t>(10 * n), &iface[n]));
    }
  }
};

TEST(AmplitudeCli, SineInterfaceTo1e3OfAmplitude) {
  SineRun run;
  // X = 0 sits on the periodic seam (needs the wrap), X = 0.25 at a node of the wave (elevation = mean),
  // 0.37 anywhere. Issue 5 item 3: within 1e-3 of the amplitude (A0 = 0.05) at 64 particles per wavelength.
  double worst = 0.0;
  for (const double X : {0.0, 0.25, 0.37}) {
    std::string out;
    ASSERT_EQ(synth::run_command(synth::exe() + " amplitude " + run.tmp.path.string() + " --x " + std::to_string(X),
                                 &out),
              0)
        << out;
    std::string header;
    const auto rows = synth::parse_csv(out, &header);
    EXPECT_EQ(header, "time,elevation,amplitude");
    ASSERT_EQ(rows.size(), times.size());
    for (std::size_t n = 0; n < times.size(); ++n) {
      const double exact = amp(times[n]) * std::cos(k * X);
      EXPECT_NEAR(rows[n][1], 0.5 + exact, 1e-3 * 0.05) << "X " << X << " t " << times[n];
      // Initial mean level: the mean of 64 equally spaced samples of a full period of cos is exactly 0.5.
      EXPECT_NEAR(rows[n][2], exact, 1e-3 * 0.05) << "X " << X << " t " << times[n];
      worst = std::max(worst, std::abs(rows[n][2] - exact) / 0.05);
    }
  }
  std::cout << "max |amplitude - exact| / A0 = " << worst << "\n";
  // Not the nearest particle: at X = 0 the nearest particles sit at +-dx/2, 0.5 % of A below the crest.
  std::string out;
  ASSERT_EQ(synth::run_command(synth::exe() + " amplitude " + run.tmp.path.string() + " --x 0 --fluid lower", &out), 0);
  EXPECT_NEAR(synth::parse_csv(out)[0][2], 0.05, 1e-4 * 0.05);
  // An unknown fluid; a fluid without interface particles.
  EXPECT_EQ(synth::run_command(synth::exe() + " amplitude " + run.tmp.path.string() + " --x 0 --fluid oil", &out), 2);
  EXPECT_NE(out.find("unknown fluid 'oil'"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(synth::exe() + " amplitude " + run.tmp.path.string() + " --x 0 --fluid upper", &out), 2);
  EXPECT_NE(out.find("no interface particle"), std::string::npos) << out;
}

TEST(ExtremesCli, LowestAndHighestInterfacePoint) {
  SineRun run;
  std::string out;
  ASSERT_EQ(synth::run_command(synth::exe() + " extremes " + run.tmp.path.string(), &out), 0) << out;
  std::string header;
  const auto rows = synth::parse_csv(out, &header);
  EXPECT_EQ(header, "time,y_min,y_max");
  ASSERT_EQ(rows.size(), times.size());
  for (std::size_t n = 0; n < times.size(); ++n) {
    double lo = 1e9, hi = -1e9;
    for (const auto& p : run.iface[n]) {
      lo = std::min(lo, p.y());
      hi = std::max(hi, p.y());
    }
    EXPECT_NEAR(rows[n][0], times[n], 1e-14);
    EXPECT_DOUBLE_EQ(rows[n][1], lo);
    EXPECT_DOUBLE_EQ(rows[n][2], hi);
    // ... which are the sine's extremes sampled at x = dx/2: 0.5 +- |A| cos(k dx / 2).
    EXPECT_NEAR(hi - lo, 2.0 * std::abs(amp(times[n])) * std::cos(k * dx / 2), 1e-12);
  }
}

TEST(InterfaceCli, CurvatureAndNormalOfTheSine) {
  SineRun run;
  std::string out;
  ASSERT_EQ(synth::run_command(synth::exe() + " interface " + run.tmp.path.string() + " --time 0.02", &out), 0) << out;
  std::string header;
  const auto rows = synth::parse_csv(out, &header);
  EXPECT_EQ(header, "time,x,y,curvature,normal_x,normal_y");
  ASSERT_EQ(rows.size(), 64u);  // the snapshot nearest t = 0.02 is t = 0, one row per interface particle
  const double a = amp(0.0);
  double worst_k = 0.0, worst_n = 0.0;
  for (const auto& r : rows) {
    EXPECT_EQ(r[0], 0.0);
    const double x = r[1];
    // y = 0.5 + a cos(kx): y' = -a k sin, y'' = -a k^2 cos. Normal from "lower" (phase 0, below) to
    // "upper": (-y', 1) / sqrt(1 + y'^2); curvature positive where the curve bends around phase 0 (crest).
    const double yp = -a * k * std::sin(k * x), ypp = -a * k * k * std::cos(k * x);
    const double kappa = -ypp / std::pow(1.0 + yp * yp, 1.5);
    const Vec2 normal = Vec2{-yp, 1.0}.normalized();
    worst_k = std::max(worst_k, std::abs(r[3] - kappa));
    worst_n = std::max(worst_n, (Vec2{r[4], r[5]} - normal).norm());
  }
  std::cout << "max curvature error " << worst_k << " (peak curvature " << a * k * k << "), max normal error "
            << worst_n << "\n";
  // The quadratic fit over 3.5 dx (curvature.hpp) has an O((k r)^2) relative error, (k r)^2 = 0.12 times a
  // constant of the weight ~ 1/10: allow 3 % of the peak curvature, and 1e-2 in the normal.
  EXPECT_LT(worst_k, 0.03 * a * k * k);
  EXPECT_LT(worst_n, 1e-2);
  // All snapshots without --time.
  ASSERT_EQ(synth::run_command(synth::exe() + " interface " + run.tmp.path.string(), &out), 0);
  EXPECT_EQ(synth::parse_csv(out).size(), 64u * times.size());
  // A time outside the run: exit 2, the message gives the run's time range.
  EXPECT_EQ(synth::run_command(synth::exe() + " interface " + run.tmp.path.string() + " --time 7", &out), 2);
  EXPECT_NE(out.find("outside the run"), std::string::npos) << out;
  EXPECT_NE(out.find("t = 0 ... 0.3"), std::string::npos) << out;
}

}  // namespace
