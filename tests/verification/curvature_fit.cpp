// Verification of the interface curve fit (seed paper Appendix and Fig. 1; method-notes §7;
// ../shared/spec/validation.md, row "curvature fit"): curvature of points on a circle, an ellipse and
// a sine curve converges at second order with the point spacing, and the signs follow the convention
// of curvature.hpp.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "mlpgr/curvature.hpp"
#include "mlpgr/errors.hpp"
#include "mlpgr/mls.hpp"

namespace {

using mlpgr::Vec2;
constexpr double pi = std::numbers::pi;

// The seven point spacings (arc length) of seed Fig. 1 / validation.md.
constexpr std::array<double, 7> spacings{0.167, 0.1, 0.063, 0.05, 0.033, 0.02, 0.013};
// Fit radius / spacing: method-notes §7 proposes 3-4 dx; 3.5 is the cases' default (case.hpp).
constexpr double radius_factor = 3.5;

// Points on a curve with, for each, the exact (signed) curvature, the unit normal the fit must be
// oriented to (the `side` argument) and whether the point enters E_L2.
struct Sample {
  std::vector<Vec2> pos;
  std::vector<Vec2> normal;   // exact unit normal
  std::vector<double> kappa;  // exact curvature, > 0 when the centre of curvature is on the -normal side
  std::vector<char> counted;
  double spacing = 0;  // actual arc-length spacing of the points
};

// A plane curve given by its parameter t: position, unit normal and signed curvature at t.
struct Curve {
  std::string name;
  std::function<Vec2(double)> pos;
  std::function<Vec2(double)> normal;
  std::function<double(double)> kappa;
  std::function<double(double)> speed;  // |d pos / dt|
  double t0, t1;
  bool closed;
  double count_t0, count_t1;  // points with t in [count_t0, count_t1] enter E_L2
};

// Arc length s(t) = int_{t0}^{t} speed: 5-point Gauss-Legendre on many panels (speed is smooth, so
// this is exact to rounding), inverted by Newton. Used to place points at equal arc-length spacing.
class ArcLength {
 public:
  ArcLength(std::function<double(double)> speed, double t0, double t1, int panels = 4096)
      : speed_(std::move(speed)), t0_(t0), dt_((t1 - t0) / panels), cumulative_(panels + 1, 0.0) {
    for (int k = 0; k < panels; ++k) {
      cumulative_[k + 1] = cumulative_[k] + integral(t0_ + k * dt_, t0_ + (k + 1) * dt_);
    }
  }
  [[nodiscard]] double total() const { return cumulative_.back(); }
  [[nodiscard]] double parameter_at(double s) const {
    const auto it = std::upper_bound(cumulative_.begin(), cumulative_.end(), s);
    const int k = std::clamp(static_cast<int>(it - cumulative_.begin()) - 1, 0,
                             static_cast<int>(cumulative_.size()) - 2);
    const double tk = t0_ + k * dt_;
    double t = tk + (s - cumulative_[k]) / speed_(tk);
    for (int iter = 0; iter < 8; ++iter) t -= (cumulative_[k] + integral(tk, t) - s) / speed_(t);
    return t;
  }

 private:
  [[nodiscard]] double integral(double a, double b) const {
    static constexpr std::array<double, 5> x{0.0, -0.5384693101056831, 0.5384693101056831,
                                             -0.9061798459386640, 0.9061798459386640};
    static constexpr std::array<double, 5> w{0.5688888888888889, 0.4786286704993665, 0.4786286704993665,
                                             0.2369268850592605, 0.2369268850592605};
    const double m = 0.5 * (a + b), h = 0.5 * (b - a);
    double sum = 0.0;
    for (int i = 0; i < 5; ++i) sum += w[i] * speed_(m + h * x[i]);
    return h * sum;
  }
  std::function<double(double)> speed_;
  double t0_, dt_;
  std::vector<double> cumulative_;
};

Curve circle() {
  return {"circle",
          [](double t) { return Vec2(std::cos(t), std::sin(t)); },
          [](double t) { return Vec2(std::cos(t), std::sin(t)); },  // outward: centre on -normal, kappa = +1
          [](double) { return 1.0; },
          [](double) { return 1.0; },
          0.0,
          2 * pi,
          true,
          0.0,
          2 * pi};
}

// (x/2)^2 + y^2 = 1: x = 2 cos t, y = sin t; kappa = 2 / (x^2/4 + 4 y^2)^{3/2} (validation.md).
Curve ellipse() {
  return {"ellipse",
          [](double t) { return Vec2(2 * std::cos(t), std::sin(t)); },
          [](double t) { return Vec2(std::cos(t), 2 * std::sin(t)).normalized(); },  // outward
          [](double t) {
            const double x = 2 * std::cos(t), y = std::sin(t);
            return 2.0 / std::pow(x * x / 4 + 4 * y * y, 1.5);
          },
          [](double t) { return std::hypot(2 * std::sin(t), std::cos(t)); },
          0.0,
          2 * pi,
          true,
          0.0,
          2 * pi};
}

// y = sin x on [0, 4 pi]; E_L2 over [pi, 3 pi] (one whole period, far from the ends). With the normal
// pointing up, the centre of curvature is below where y'' = -sin x < 0, so the signed exact value is
// kappa = sin x / (1 + cos^2 x)^{3/2}, whose magnitude is validation.md's |sin x| / (1 + cos^2 x)^{3/2}.
Curve sine() {
  return {"sine",
          [](double t) { return Vec2(t, std::sin(t)); },
          [](double t) { return Vec2(-std::cos(t), 1.0).normalized(); },
          [](double t) { return std::sin(t) / std::pow(1 + std::cos(t) * std::cos(t), 1.5); },
          [](double t) { return std::sqrt(1 + std::cos(t) * std::cos(t)); },
          0.0,
          4 * pi,
          false,
          pi,
          3 * pi};
}

// Reproducible standard normal deviates: mt19937_64 is fully specified by the standard and Box-Muller
// is written out, so the jittered point sets are the same with every standard library.
class Gaussian {
 public:
  explicit Gaussian(std::uint64_t seed) : engine_(seed) {}
  double operator()() {
    const double u1 = (static_cast<double>(engine_() >> 11) + 1.0) * 0x1.0p-53;  // (0, 1]
    const double u2 = static_cast<double>(engine_() >> 11) * 0x1.0p-53;
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * pi * u2);
  }

 private:
  std::mt19937_64 engine_;
};

// Points at equal arc-length spacing (computed numerically for the ellipse and the sine, see
// ArcLength): closed curves get N = round(L / h) points at spacing L / N; the open sine curve gets points
// at exactly h from its start.
Sample sample(const Curve& c, double h, double along_jitter = 0.0, std::uint64_t seed = 0) {
  const ArcLength arc(c.speed, c.t0, c.t1);
  const double length = arc.total();
  Sample s;
  int n = 0;
  if (c.closed) {
    n = static_cast<int>(std::lround(length / h));
    s.spacing = length / n;
  } else {
    n = static_cast<int>(std::floor(length / h)) + 1;
    s.spacing = h;
  }
  Gaussian g(seed);
  for (int i = 0; i < n; ++i) {
    const double t =
        arc.parameter_at(i * s.spacing + (along_jitter > 0 ? along_jitter * s.spacing * g() : 0.0));
    s.pos.push_back(c.pos(t));
    s.normal.push_back(c.normal(t));
    s.kappa.push_back(c.kappa(t));
    s.counted.push_back(t >= c.count_t0 - 1e-12 && t <= c.count_t1 + 1e-12);
  }
  return s;
}

// Moves every point along the exact normal by a Gaussian amount of standard deviation
// `fraction` x spacing; the reference curvature stays that of the foot point on the curve.
void jitter_along_normal(Sample& s, double fraction, std::uint64_t seed) {
  Gaussian g(seed);
  for (std::size_t i = 0; i < s.pos.size(); ++i) s.pos[i] += fraction * s.spacing * g() * s.normal[i];
}

struct FitErrors {
  double e_l2 = 0;           // sqrt(sum (kappa - kappa_a)^2 / sum kappa_a^2), seed / validation.md
  double normal_max = 0;     // max angle (rad) between the fitted and the exact normal
  int failed = 0;            // fits that returned ok = false on counted points
  int wrong_side = 0;        // fitted normals not on the side of `side`
  int min_points = 1 << 30;  // fewest points in a fit
};

// Fits every counted point against all the other points within radius (brute-force neighbour search,
// so the test does not depend on the engine's neighbour lists), with side = the exact normal.
FitErrors measure(const Sample& s, double radius) {
  FitErrors e;
  double num = 0, den = 0;
  std::vector<Vec2> offsets;
  for (std::size_t i = 0; i < s.pos.size(); ++i) {
    if (!s.counted[i]) continue;
    offsets.clear();
    for (std::size_t j = 0; j < s.pos.size(); ++j) {
      const Vec2 d = s.pos[j] - s.pos[i];
      if (j != i && d.norm() < radius) offsets.push_back(d);
    }
    const mlpgr::CurveFit fit = mlpgr::fit_interface_curve(offsets, radius, s.normal[i]);
    if (!fit.ok) {
      ++e.failed;
      continue;
    }
    e.min_points = std::min(e.min_points, fit.points);
    if (fit.normal.dot(s.normal[i]) <= 0) ++e.wrong_side;
    const double cross = fit.normal.x() * s.normal[i].y() - fit.normal.y() * s.normal[i].x();
    e.normal_max = std::max(e.normal_max, std::atan2(std::abs(cross), fit.normal.dot(s.normal[i])));
    num += (fit.kappa - s.kappa[i]) * (fit.kappa - s.kappa[i]);
    den += s.kappa[i] * s.kappa[i];
  }
  e.e_l2 = std::sqrt(num / den);
  return e;
}

// Least-squares slope of log(error) against log(spacing) over all the points.
double fitted_order(const std::vector<double>& h, const std::vector<double>& err) {
  const std::size_t n = h.size();
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double x = std::log(h[i]), y = std::log(err[i]);
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
  }
  return (n * sxy - sx * sy) / (n * sxx - sx * sx);
}

struct Table {
  std::vector<double> h;
  std::vector<FitErrors> errors;
};

// E_L2 for one curve at the seven spacings, optionally with normal jitter, printed as a table row.
Table convergence(const Curve& c, double jitter_fraction, std::uint64_t seed, double along = 0.0) {
  Table t;
  for (const double h : spacings) {
    Sample s = sample(c, h, along, seed);
    if (jitter_fraction > 0) jitter_along_normal(s, jitter_fraction, seed);
    t.h.push_back(s.spacing);
    t.errors.push_back(measure(s, radius_factor * s.spacing));
  }
  return t;
}

void print_table(const char* title, const std::vector<Curve>& curves, const std::vector<Table>& tables) {
  std::printf("%s\n%-8s", title, "spacing");
  for (const Curve& c : curves) std::printf(" %12s", c.name.c_str());
  std::printf("\n");
  for (std::size_t k = 0; k < spacings.size(); ++k) {
    std::printf("%-8.3f", spacings[k]);
    for (const Table& t : tables) std::printf(" %12.4e", t.errors[k].e_l2);
    std::printf("\n");
  }
  std::printf("%-8s", "order");
  for (const Table& t : tables) {
    std::vector<double> e;
    for (const FitErrors& f : t.errors) e.push_back(f.e_l2);
    std::printf(" %12.3f", fitted_order(t.h, e));
  }
  std::printf("\n");
}

std::vector<double> l2_errors(const Table& t) {
  std::vector<double> e;
  for (const FitErrors& f : t.errors) e.push_back(f.e_l2);
  return e;
}

// Seed Fig. 1: second-order convergence of the curvature of the fitted curve.
// 1.8: acceptance of the curvature-fit row of ../shared/spec/validation.md.
TEST(CurvatureFit, SecondOrderOnCircleEllipseAndSine) {
  const std::vector<Curve> curves{circle(), ellipse(), sine()};
  std::vector<Table> tables;
  for (const Curve& c : curves) tables.push_back(convergence(c, 0.0, 0));
  print_table("E_L2 of kappa, points at equal arc-length spacing, fit radius 3.5 x spacing", curves, tables);
  for (std::size_t i = 0; i < curves.size(); ++i) {
    SCOPED_TRACE(curves[i].name);
    EXPECT_GE(fitted_order(tables[i].h, l2_errors(tables[i])), 1.8);
    std::vector<double> normal_err;
    for (const FitErrors& f : tables[i].errors) {
      EXPECT_EQ(f.failed, 0);
      EXPECT_EQ(f.wrong_side, 0);
      EXPECT_GE(f.min_points, 7);  // 3.5 x spacing on each side: x0 and 3 points either way
      normal_err.push_back(std::max(f.normal_max, 1e-16));
    }
    // The normal comes from the fitted slope; on a smooth curve it converges too. 1.8: same
    // second-order expectation as kappa (the slope of a quadratic fit is at least second-order accurate).
    std::printf("%s: max normal angle error %.3e (h = 0.167) -> %.3e (h = 0.013), order %.3f\n",
                curves[i].name.c_str(), normal_err.front(), normal_err.back(),
                fitted_order(tables[i].h, normal_err));
    if (curves[i].name == "circle") {
      // Equally spaced points on a circle are symmetric about every point: the PCA normal is the
      // radius and the fitted slope vanishes, so the normal is exact to rounding.
      EXPECT_LT(normal_err.back(), 1e-12);
    } else {
      EXPECT_GE(fitted_order(tables[i].h, normal_err), 1.8);
    }
  }
}

// validation.md: "with 2 % random normal jitter the fit still converges". Interpretation used here:
// "normal" = normally distributed; each point is moved ALONG the curve by a Gaussian arc length of
// standard deviation 2 % of the spacing (fixed seed), so the points stay interface points but their
// spacing is irregular, which is the disorder the seed's MLS fit is meant to tolerate (seed Appendix:
// "to ensure a smooth curve even with irregularly distributed interface particles"). Displacing the
// points OFF the curve by 2 % of the spacing cannot converge with a radius proportional to the
// spacing: the second derivative amplifies the scatter as sigma / h^2 = 0.02 / h, see the next test.
// Asserted: E_L2 falls from the coarsest to the finest spacing and never rises by more than 10 % from
// one spacing to the next (the "monotone or nearly" criterion of the task; irregular points make E_L2
// a noisy function of h).
TEST(CurvatureFit, StillConvergesWithTwoPercentGaussianJitterAlongTheCurve) {
  const std::vector<Curve> curves{circle(), ellipse(), sine()};
  std::vector<Table> tables;
  for (const Curve& c : curves) tables.push_back(convergence(c, 0.0, 20240611, 0.02));
  print_table("E_L2 of kappa, 2 % Gaussian jitter along the curve (sd 0.02 x spacing), radius 3.5 x spacing",
              curves, tables);
  for (std::size_t i = 0; i < curves.size(); ++i) {
    SCOPED_TRACE(curves[i].name);
    const std::vector<double> e = l2_errors(tables[i]);
    EXPECT_LT(e.back(), e.front());
    // Irregular spacing leaves a first-order term (the cubic of the curve projects onto x'^2 when the
    // stencil is asymmetric), so at least first-order convergence is expected: over the factor 12.8 in
    // spacing, E_L2 must fall at least 10x.
    EXPECT_LT(e.back(), 0.1 * e.front());
    for (std::size_t k = 1; k < e.size(); ++k) EXPECT_LE(e[k], 1.1 * e[k - 1]) << "spacing " << spacings[k];
    for (const FitErrors& f : tables[i].errors) {
      EXPECT_EQ(f.failed, 0);
      EXPECT_EQ(f.wrong_side, 0);
    }
  }
}

// Points displaced along the normal by a Gaussian of sd sigma = 2 % of the spacing (fixed seed): the
// fit is linear in the data, so the curvature error is the truncation error plus the propagated
// scatter, std(kappa) = 2 sigma sqrt(e_2^T A^-1 (sum w^2 p p^T) A^-1 e_2) for the weighted LS of
// y' = a0 + a1 x' + a2 x'^2 over the stencil x'_j = j h, |j| h < 3.5 h, w = quartic(|x'| / 3.5 h).
// That is about 0.48 sigma / h^2: E_L2 GROWS like 1 / h. On the unit circle (kappa_a = 1, E_L2 = rms
// error) the measured E_L2 must match sqrt(E_clean^2 + std^2); the tolerance 4 / sqrt(N) covers the
// sampling error of an rms over N correlated points (about 3 sigma for the chi distribution with
// neighbouring fits sharing points). All three curves are printed.
TEST(CurvatureFit, OffCurveScatterIsAmplifiedAsLeastSquaresPredicts) {
  constexpr double sigma_fraction = 0.02;
  // Propagation factor of the stencil, in units of sigma / h^2.
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero(), b = Eigen::Matrix3d::Zero();
  for (int j = -3; j <= 3; ++j) {
    const double w = mlpgr::quartic_weight(std::abs(j) / radius_factor);
    const Eigen::Vector3d p(1.0, j, double(j) * j);
    a += w * p * p.transpose();
    b += w * w * p * p.transpose();
  }
  const Eigen::Matrix3d ai = a.inverse();
  const double factor = 2.0 * std::sqrt((ai * b * ai)(2, 2));

  const std::vector<Curve> curves{circle(), ellipse(), sine()};
  std::vector<Table> clean, noisy;
  for (const Curve& c : curves) {
    clean.push_back(convergence(c, 0.0, 0));
    noisy.push_back(convergence(c, sigma_fraction, 20240611));
  }
  print_table("E_L2 of kappa, points displaced along the normal by a Gaussian of sd 0.02 x spacing", curves,
              noisy);
  std::printf("predicted scatter on the unit circle: %.3f sigma / h^2 = %.4f / h\n", factor,
              factor * sigma_fraction);
  for (std::size_t k = 0; k < spacings.size(); ++k) {
    const double h = clean[0].h[k];
    const double n = std::round(2 * pi / h);
    const double predicted = std::hypot(clean[0].errors[k].e_l2, factor * sigma_fraction / h);
    const double measured = noisy[0].errors[k].e_l2;
    std::printf("  h = %.3f: circle E_L2 %.4e, predicted %.4e, ratio %.3f\n", spacings[k], measured,
                predicted, measured / predicted);
    EXPECT_NEAR(measured / predicted, 1.0, 4.0 / std::sqrt(n)) << "spacing " << spacings[k];
  }
}

// Sign convention of curvature.hpp / method-notes §5.1: with side pointing from l to k, a droplet of l
// inside k has kappa = +1/R (the centre of curvature is on the -normal side) and the normal points out;
// with side pointing in, kappa = -1/R and the normal points in; with no side, the normal points away
// from the centre and kappa >= 0. Tolerance 5e-3 relative: the error depends on spacing / R only, and the
// unit-circle E_L2 at spacing 0.05 (= 0.025 / 0.5 here) is 3.3e-3 (first table).
TEST(CurvatureFit, SignsFollowTheSideOnAnOffsetCircle) {
  const double r = 0.5, h = 0.025;
  const Vec2 centre(0.3, -0.2);
  const int n = static_cast<int>(std::lround(2 * pi * r / h));
  std::vector<Vec2> pts;
  for (int i = 0; i < n; ++i)
    pts.push_back(centre + r * Vec2(std::cos(2 * pi * i / n), std::sin(2 * pi * i / n)));
  for (const int i0 : {0, 7, 40, 101}) {
    std::vector<Vec2> offsets;
    for (int j = 0; j < n; ++j)
      if (j != i0) offsets.push_back(pts[j] - pts[i0]);
    const Vec2 out = (pts[i0] - centre).normalized();
    const double radius = radius_factor * h;
    const mlpgr::CurveFit outward = mlpgr::fit_interface_curve(offsets, radius, 3.0 * out + Vec2(0.5, 0.0));
    const mlpgr::CurveFit inward = mlpgr::fit_interface_curve(offsets, radius, -out);
    const mlpgr::CurveFit none = mlpgr::fit_interface_curve(offsets, radius, Vec2::Zero());
    ASSERT_TRUE(outward.ok && inward.ok && none.ok);
    EXPECT_NEAR(outward.kappa, 1 / r, 5e-3 / r);
    EXPECT_NEAR(inward.kappa, -1 / r, 5e-3 / r);
    EXPECT_NEAR(none.kappa, 1 / r, 5e-3 / r);
    EXPECT_GT(outward.normal.dot(out), 1 - 1e-12);
    EXPECT_GT(inward.normal.dot(-out), 1 - 1e-12);
    EXPECT_GT(none.normal.dot(out), 1 - 1e-12);
    EXPECT_NEAR(outward.normal.norm(), 1.0, 1e-14);
    EXPECT_EQ(outward.points, 7);  // x0 and 3 neighbours each way within 3.5 h
  }
}

// A straight line at 30 degrees, sampled irregularly: the fit reproduces it exactly (a quadratic basis
// contains lines), so kappa = 0 to rounding and the normal is the line's normal, on the side given.
TEST(CurvatureFit, FlatLineHasZeroCurvatureAndNormalTowardsSide) {
  const Vec2 t(std::cos(pi / 6), std::sin(pi / 6));
  const Vec2 nrm(-t.y(), t.x());
  const std::vector<double> s{-0.31, -0.2, -0.13, -0.05, 0.04, 0.1, 0.22, 0.3};
  std::vector<Vec2> offsets;
  for (const double si : s) offsets.push_back(si * t);
  for (const Vec2& side : {Vec2(0.2, 1.0), Vec2(-0.2, -1.0)}) {
    const mlpgr::CurveFit fit = mlpgr::fit_interface_curve(offsets, 0.35, side);
    ASSERT_TRUE(fit.ok);
    EXPECT_NEAR(fit.kappa, 0.0, 1e-12);
    const Vec2 expect = nrm.dot(side) > 0 ? nrm : Vec2(-nrm);
    EXPECT_GT(fit.normal.dot(expect), 1 - 1e-12);
    EXPECT_EQ(fit.points, 9);
  }
  const mlpgr::CurveFit free = mlpgr::fit_interface_curve(offsets, 0.35, Vec2::Zero());
  ASSERT_TRUE(free.ok);
  EXPECT_NEAR(free.kappa, 0.0, 1e-12);
  EXPECT_NEAR(std::abs(free.normal.dot(nrm)), 1.0, 1e-12);
}

// Cases the fit must refuse rather than invent a curve for.
TEST(CurvatureFit, RefusesDegenerateNeighbourhoods) {
  const Vec2 side(0.0, 1.0);
  EXPECT_FALSE(mlpgr::fit_interface_curve({}, 1.0, side).ok);  // x0 alone
  const std::vector<Vec2> one{Vec2(0.1, 0.0)};
  EXPECT_FALSE(mlpgr::fit_interface_curve(one, 1.0, side).ok);  // two points
  const std::vector<Vec2> far{Vec2(2.0, 0.0), Vec2(-2.0, 0.0), Vec2(0.0, 3.0)};
  const mlpgr::CurveFit outside = mlpgr::fit_interface_curve(far, 1.0, side);
  EXPECT_FALSE(outside.ok);  // all beyond the radius
  EXPECT_EQ(outside.points, 1);
  const std::vector<Vec2> with_self{Vec2(0.0, 0.0), Vec2(0.1, 0.0)};
  EXPECT_FALSE(mlpgr::fit_interface_curve(with_self, 1.0, side).ok);  // a zero offset is x0 itself
  // A whole small ring inside the radius: no single-valued y'(x') exists (isotropic point cloud).
  std::vector<Vec2> ring;
  for (int i = 1; i < 12; ++i)
    ring.push_back(Vec2(0.1 * std::cos(2 * pi * i / 12) - 0.1, 0.1 * std::sin(2 * pi * i / 12)));
  EXPECT_FALSE(mlpgr::fit_interface_curve(ring, 1.0, side).ok);
  EXPECT_THROW(mlpgr::fit_interface_curve(one, 0.0, side), mlpgr::InputError);
}

}  // namespace
