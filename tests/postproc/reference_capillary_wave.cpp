// Exact references of mlpgr-postproc (`reference capillary-wave`, `reference laplace`,
// ../shared/spec/interfaces.md §1.2) against tables computed independently of this code
// (../shared/reference/README.md) and against limits the formula must reproduce.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "mlpgr/errors.hpp"
#include "reference.hpp"

namespace {

using mlpgr::postproc::capillary_wave_omega0;
using mlpgr::postproc::CapillaryWaveParameters;
using mlpgr::postproc::laplace_jump;
using mlpgr::postproc::prosperetti_amplitude;

/// Numeric rows of a whitespace-separated table; lines starting with '#' are comments.
std::vector<std::vector<double>> read_table(const std::string& path) {
  std::ifstream in(path);
  if (!in) ADD_FAILURE() << "cannot open " << path;
  std::vector<std::vector<double>> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream is(line);
    std::vector<double> row;
    double v = 0.0;
    while (is >> v) row.push_back(v);
    if (!row.empty()) rows.push_back(row);
  }
  return rows;
}

// Wang & Tong (2010) / seed paper §4.2 set-up, ../shared/spec/validation.md (capillary-wave).
CapillaryWaveParameters wang_tong(double nu) {
  return {.density_l = 100.0,
          .density_k = 100.0,
          .kinematic_viscosity = nu,
          .surface_tension = 30.0,
          .wavelength = 1.0,
          .amplitude = 0.01};
}

TEST(CapillaryWaveReference, Omega0MatchesTheSeedCase) {
  // omega0 = 6.0997977029 1/s, header of ../shared/reference/capwave_prosperetti_wangtong.dat (11 digits).
  EXPECT_NEAR(capillary_wave_omega0(wang_tong(0.01)), 6.0997977029, 1e-9);
}

TEST(CapillaryWaveReference, AgreesWithTheWangTongTableForAllFourViscosities) {
  const auto rows = read_table(std::string(MLPGR_SHARED_DIR) + "/reference/capwave_prosperetti_wangtong.dat");
  ASSERT_EQ(rows.size(), 601u);  // tau = 0 ... 30 step 0.05
  const std::vector<double> viscosities{0.001, 0.01, 0.05, 0.075};
  const double omega0 = capillary_wave_omega0(wang_tong(0.01));
  std::vector<double> times;
  for (const auto& r : rows) {
    ASSERT_EQ(r.size(), 6u);
    times.push_back(r[0] / omega0);  // the table was computed at exact tau; its t column has 8 decimals
  }
  EXPECT_DOUBLE_EQ(rows.back()[0], 30.0);
  for (std::size_t c = 0; c < viscosities.size(); ++c) {
    const CapillaryWaveParameters p = wang_tong(viscosities[c]);
    const std::vector<double> a = prosperetti_amplitude(p, times);
    double max_dev = 0.0;
    double at_tau = 0.0;
    for (std::size_t n = 0; n < rows.size(); ++n) {
      const double dev = std::abs(a[n] / p.amplitude - rows[n][2 + c]);
      if (dev > max_dev) {
        max_dev = dev;
        at_tau = rows[n][0];
      }
    }
    // 1e-6 of a0: the table (mpmath, 30 digits) is printed with 9 significant digits, so anything
    // above ~1e-8 is an error of ours; 1e-6 is the agreement the postproc issue asks for.
    EXPECT_LT(max_dev, 1e-6) << "nu = " << viscosities[c] << ", worst at tau = " << at_tau;
    std::cout << "nu = " << viscosities[c] << ": max |a/a0 - table| = " << max_dev << " at tau = " << at_tau
              << "\n";
  }
}

TEST(CapillaryWaveReference, AgreesWithBasiliskTableAtLaplaceNumber3000) {
  // The table's own set-up (Popinet & Zaleski 1999, Basilisk src/test/prosperetti.h): rho = 1, sigma = 1,
  // lambda = 1, mu = 0.0182571749236, a0 = 0.01; it lists tau = omega0 t and |a|.
  const auto rows =
      read_table(std::string(MLPGR_SHARED_DIR) + "/reference/capwave_prosperetti_La3000_basilisk.dat");
  ASSERT_EQ(rows.size(), 738u);
  const CapillaryWaveParameters p{.density_l = 1.0,
                                  .density_k = 1.0,
                                  .kinematic_viscosity = 0.0182571749236,
                                  .surface_tension = 1.0,
                                  .wavelength = 1.0,
                                  .amplitude = 0.01};
  const double omega0 = capillary_wave_omega0(p);
  std::vector<double> times;
  for (const auto& r : rows) {
    ASSERT_EQ(r.size(), 2u);
    times.push_back(r[0] / omega0);
  }
  const std::vector<double> a = prosperetti_amplitude(p, times);
  double max_dev = 0.0;
  double at_tau = 0.0;
  for (std::size_t n = 0; n < rows.size(); ++n) {
    const double dev = std::abs(std::abs(a[n]) - rows[n][1]) / p.amplitude;
    if (dev > max_dev) {
      max_dev = dev;
      at_tau = rows[n][0];
    }
  }
  // 2e-5 of a0: the table has 6 significant digits in both columns, and the project's independent
  // implementation differs from it by 1.5e-5 of a0 (../shared/reference/README.md).
  EXPECT_LT(max_dev, 2e-5) << "worst at tau = " << at_tau;
  std::cout << "Basilisk La = 3000: max ||a| - table| / a0 = " << max_dev << " at tau = " << at_tau << "\n";
}

TEST(CapillaryWaveReference, InviscidLimitIsUndampedCosine) {
  // nu = 0: the quartic is z^4 + omega0^2 = 0 and the sum must reduce to a0 cos(omega0 t)
  // (../shared/notes/prosperetti.md §2.2, "Checks"). Unequal densities exercise beta != 1/4.
  // 1e-12 of a0: pure round-off of four O(1) terms over ~5 periods.
  for (const double rho_k : {100.0, 1.0}) {
    CapillaryWaveParameters p = wang_tong(0.0);
    p.density_k = rho_k;
    const double omega0 = capillary_wave_omega0(p);
    std::vector<double> times;
    for (int n = 0; n <= 300; ++n) times.push_back(0.1 * n / omega0);
    const std::vector<double> a = prosperetti_amplitude(p, times);
    for (std::size_t n = 0; n < times.size(); ++n)
      ASSERT_NEAR(a[n] / p.amplitude, std::cos(omega0 * times[n]), 1e-12)
          << "rho_k = " << rho_k << ", n = " << n;
  }
}

TEST(CapillaryWaveReference, StartsAtA0AndDecaysForUnequalDensities) {
  // a(0) = a0 exactly (the partial fractions sum to one, notes §2.2), here with beta != 1/4 where the
  // erfc(sqrt(e t)) lead term is present; viscosity must damp the wave: |a| stays below a0 and the
  // envelope of the last periods is far below it. 1e-12: round-off.
  CapillaryWaveParameters p = wang_tong(0.01);
  p.density_k = 10.0;
  const double omega0 = capillary_wave_omega0(p);
  std::vector<double> times;
  for (int n = 0; n <= 600; ++n) times.push_back(0.05 * n / omega0);
  const std::vector<double> a = prosperetti_amplitude(p, times);
  EXPECT_NEAR(a.front(), p.amplitude, 1e-12 * p.amplitude);
  for (std::size_t n = 1; n < a.size(); ++n) ASSERT_LT(std::abs(a[n]), p.amplitude) << "n = " << n;
  double tail = 0.0;
  for (std::size_t n = 500; n < a.size(); ++n) tail = std::max(tail, std::abs(a[n]));
  EXPECT_LT(tail, 0.2 * p.amplitude);
}

TEST(CapillaryWaveReference, UnequalDensitiesAndOverdampedAgreeWithHighPrecisionEvaluation) {
  // beta != 1/4 (lead erfc term present) and the overdamped regime (two real roots) are not in the
  // shared tables. Reference: a 40-digit mpmath evaluation of the Python algorithm of
  // ../shared/notes/prosperetti.md §2.3 (mpmath.polyroots, mpmath.erfc, no Faddeeva function), run
  // once for this test and printed to 12 significant digits; 1e-10 of a0 covers that rounding.
  struct Case {
    double density_k;
    double nu;
    std::vector<double> a_over_a0;  // at tau = 1, 3, 10, 30
  };
  const std::vector<Case> cases{
      {10.0, 0.01, {0.576619286428, -0.762407768803, -0.438520305785, -0.0693245722527}},
      {0.0, 0.075, {0.663597017262, -0.218379575762, 0.00953911951995, -9.60813969352e-6}},
      {10.0, 1.0, {0.91485156045, 0.740295667962, 0.352674398068, 0.0423920629501}},
      {100.0, 10.0, {0.992392455656, 0.977175529948, 0.925730418505, 0.793187431878}},
  };
  for (const Case& c : cases) {
    CapillaryWaveParameters p = wang_tong(c.nu);
    p.density_k = c.density_k;
    const double omega0 = capillary_wave_omega0(p);
    const std::vector<double> taus{1.0, 3.0, 10.0, 30.0};
    std::vector<double> times;
    for (double tau : taus) times.push_back(tau / omega0);
    const std::vector<double> a = prosperetti_amplitude(p, times);
    for (std::size_t n = 0; n < taus.size(); ++n)
      EXPECT_NEAR(a[n] / p.amplitude, c.a_over_a0[n], 1e-10)
          << "rho_k = " << c.density_k << ", nu = " << c.nu << ", tau = " << taus[n];
  }
}

TEST(CapillaryWaveReference, RejectsInvalidInput) {
  EXPECT_THROW(prosperetti_amplitude(wang_tong(-0.01), std::vector<double>{0.0}), mlpgr::InputError);
  CapillaryWaveParameters p = wang_tong(0.01);
  p.surface_tension = 0.0;
  EXPECT_THROW(capillary_wave_omega0(p), mlpgr::InputError);
  EXPECT_THROW(prosperetti_amplitude(wang_tong(0.01), std::vector<double>{-1.0}), mlpgr::InputError);
}

TEST(LaplaceReference, JumpIsSigmaOverRadiusInTwoDimensions) {
  // Square-droplet case, ../shared/spec/validation.md: R = 2/sqrt(pi), sigma = 1, jump 0.886227.
  const double radius = 2.0 / std::sqrt(std::numbers::pi);
  EXPECT_NEAR(laplace_jump(radius, 1.0), 0.886227, 5e-7);  // 6 digits as printed there
  EXPECT_DOUBLE_EQ(laplace_jump(0.25, 24.5), 98.0);
  EXPECT_THROW(laplace_jump(0.0, 1.0), mlpgr::InputError);
  EXPECT_THROW(laplace_jump(1.0, -1.0), mlpgr::InputError);
}

}  // namespace
