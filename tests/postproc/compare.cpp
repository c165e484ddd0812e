// `mlpgr-postproc compare` (../shared/spec/interfaces.md §1.2): errors of a series against a reference
// interpolated in time, on made-up data with known errors (a linear reference, which linear interpolation
// reproduces exactly), on the shared Prosperetti table, and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "compare.hpp"
#include "mlpgr/errors.hpp"
#include "synthetic_run.hpp"

namespace {

void write(const std::filesystem::path& p, const std::string& text) {
  std::ofstream f(p);
  f << text;
}

TEST(CompareCli, KnownErrorsAgainstLinearReference) {
  synth::TempDir tmp("compare");
  // Reference a_ref = 2 t + 1 on t = 0, 0.5, ..., 2 (interpolated exactly); the series is a_ref + e with
  // e = +0.1, -0.2, +0.1, -0.2, +0.1 at t = 0.1, 0.6, 1.1, 1.6, 1.9, plus one row at t = 3 outside the
  // reference (skipped). max |e| = 0.2; L2 = sqrt((3 * 0.01 + 2 * 0.04) / 5); scale = max |a_ref| at the
  // compared times = 2 * 1.9 + 1 = 4.8.
  write(tmp.path / "ref.csv", "time,amplitude\n0,1\n0.5,2\n1,3\n1.5,4\n2,5\n");
  write(tmp.path / "a.csv", "time,amplitude,other\n0.1,1.3,0\n0.6,2.0,0\n1.1,3.3,0\n1.6,4.0,0\n1.9,4.9,0\n3,100,0\n");
  std::string out;
  ASSERT_EQ(synth::run_command(synth::exe() + " compare " + (tmp.path / "a.csv").string() + " --reference " +
                                   (tmp.path / "ref.csv").string() + " --column amplitude --json",
                               &out),
            0)
      << out;
  const auto j = nlohmann::json::parse(out);
  const double l2 = std::sqrt((3 * 0.01 + 2 * 0.04) / 5.0);
  EXPECT_EQ(j["points"], 5);
  EXPECT_NEAR(j["max_abs_error"].get<double>(), 0.2, 1e-12);
  EXPECT_NEAR(j["l2_error"].get<double>(), l2, 1e-12);
  EXPECT_NEAR(j["scale"].get<double>(), 4.8, 1e-12);
  EXPECT_EQ(j["scale_kind"], "max_abs_reference");
  EXPECT_NEAR(j["relative_l2_error"].get<double>(), l2 / 4.8, 1e-12);
  // CSV form and a given scale.
  ASSERT_EQ(synth::run_command(synth::exe() + " compare " + (tmp.path / "a.csv").string() + " --reference " +
                                   (tmp.path / "ref.csv").string() + " --column amplitude --scale 2",
                               &out),
            0);
  std::string header;
  const auto rows = synth::parse_csv(out, &header);
  EXPECT_EQ(header, "points,t_first,t_last,max_abs_error,l2_error,scale,relative_l2_error");
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_NEAR(rows[0][6], l2 / 2.0, 1e-12);
}

TEST(CompareCli, ProsperettiTableAgainstReferenceCommand) {
  // End to end: `reference capillary-wave` against the shared table, columns by position (t = column 2,
  // nu = 0.01 in column 4, a/a0 scaled by a0 = 0.01). The table is printed to 9 digits: errors < 1e-8 a0.
  synth::TempDir tmp("compare_pros");
  const auto a = tmp.path / "a.csv";
  std::string out;
  ASSERT_EQ(synth::run_command(synth::exe() + " reference capillary-wave --density-l 100 --density-k 100 "
                                              "--kinematic-viscosity 0.01 --surface-tension 30 --wavelength 1 "
                                              "--amplitude 0.01 --t-end 4 --dt 0.01 --out " + a.string(),
                               &out),
            0)
      << out;
  ASSERT_EQ(synth::run_command(synth::exe() + " compare " + a.string() + " --reference " + MLPGR_SHARED_DIR +
                                   "/reference/capwave_prosperetti_wangtong.dat --column amplitude "
                                   "--reference-column 4 --reference-time-column 2 --reference-factor 0.01 --json",
                               &out),
            0)
      << out;
  const auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j["points"], 401);
  // Linear interpolation of the table (step 0.0082 s) costs ~ a0 omega^2 dt^2 / 8 = 0.01 * 37 * 6.7e-5 / 8.
  EXPECT_LT(j["max_abs_error"].get<double>(), 0.01 * 37.2 * 0.0082 * 0.0082 / 8 * 1.01);
  EXPECT_GT(j["max_abs_error"].get<double>(), 0.0);
}

TEST(CompareCli, BadInput) {
  synth::TempDir tmp("compare_bad");
  write(tmp.path / "ref.csv", "time,amplitude\n0,1\n1,2\n");
  write(tmp.path / "a.csv", "time,amplitude\n5,1\n");
  write(tmp.path / "broken.csv", "time,amplitude\n0,1\n1,x\n");
  std::string out;
  const std::string base = synth::exe() + " compare ";
  EXPECT_EQ(synth::run_command(base + (tmp.path / "a.csv").string() + " --reference " +
                                   (tmp.path / "ref.csv").string() + " --column height",
                               &out),
            2);
  EXPECT_NE(out.find("no column 'height'"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(base + (tmp.path / "a.csv").string() + " --reference " +
                                   (tmp.path / "ref.csv").string() + " --column amplitude",
                               &out),
            2);
  EXPECT_NE(out.find("time range"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(base + (tmp.path / "broken.csv").string() + " --reference " +
                                   (tmp.path / "ref.csv").string() + " --column amplitude",
                               &out),
            2);
  EXPECT_NE(out.find("broken.csv:3"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(base + (tmp.path / "missing.csv").string() + " --reference " +
                                   (tmp.path / "ref.csv").string() + " --column amplitude",
                               &out),
            2);
  EXPECT_NE(out.find("missing.csv"), std::string::npos) << out;
}

}  // namespace

// The growth fit recovers n, A and B of an exact A e^{nt} + B e^{-nt} series (the Rayleigh-Taylor
// linear rate 1.14463 of validation.md) and ignores rows outside the window.
TEST(GrowthFit, RecoversRateAndCoefficientsOfExactSeries) {
  const double n = 1.14463, a0 = 0.011, b0 = 0.009;
  std::vector<double> t, a;
  for (int k = 0; k <= 200; ++k) {
    t.push_back(0.01 * k);
    a.push_back(t.back() < 0.2 || t.back() > 1.2 ? 1e3 : a0 * std::exp(n * t.back()) + b0 * std::exp(-n * t.back()));
  }
  const auto f = mlpgr::postproc::fit_growth(t, a, 0.2, 1.2);
  EXPECT_EQ(f.points, 101u);
  EXPECT_NEAR(f.rate, n, 1e-7);
  EXPECT_NEAR(f.a, a0, 1e-8);
  EXPECT_NEAR(f.b, b0, 1e-8);
  EXPECT_LT(f.rms, 1e-10);
  EXPECT_THROW(mlpgr::postproc::fit_growth(t, a, 5.0, 6.0), mlpgr::InputError);
}
