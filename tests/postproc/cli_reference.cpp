// `mlpgr-postproc reference capillary-wave` and `reference laplace` through the command line
// (../shared/spec/interfaces.md §1.2): the program's CSV against the independent Prosperetti table
// (../shared/reference/capwave_prosperetti_wangtong.dat, mpmath, 30 digits) and against sigma / R; bad
// input gives exit 2 with a message; --help works on every subcommand.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "synthetic_run.hpp"

namespace {

TEST(CliReference, CapillaryWaveMatchesIndependentTable) {
  // Seed-paper parameters of the table header: rho = 100 both, sigma = 30, lambda = 1, a0 = 0.01, nu = 0.01
  // (4th column); tau = omega0 t in [0, 30], the table's time column t is in seconds (2nd column).
  std::ifstream in(std::string(MLPGR_SHARED_DIR) + "/reference/capwave_prosperetti_wangtong.dat");
  ASSERT_TRUE(in);
  std::vector<double> t, ratio;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream is(line);
    double tau = 0, ts = 0, a1 = 0, a2 = 0;
    is >> tau >> ts >> a1 >> a2;
    t.push_back(ts);
    ratio.push_back(a2);
  }
  ASSERT_GT(t.size(), 500u);
  // The program's output grid: dt = 0.05 / omega0 reproduces the table's times (tau step 0.05).
  const double omega0 = 6.0997977029;
  std::ostringstream cmd;
  cmd.precision(17);
  cmd << synth::exe() << " reference capillary-wave --density-l 100 --density-k 100 --kinematic-viscosity 0.01"
      << " --surface-tension 30 --wavelength 1 --amplitude 0.01 --t-end " << t.back() * (1 + 1e-9)
      << " --dt " << 0.05 / omega0;
  std::string out;
  ASSERT_EQ(synth::run_command(cmd.str(), &out), 0) << out;
  std::string header;
  const auto rows = synth::parse_csv(out, &header);
  EXPECT_EQ(header, "time,amplitude");
  ASSERT_EQ(rows.size(), t.size());
  double worst = 0.0;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    // Times agree to the table's 8 printed decimals.
    ASSERT_NEAR(rows[i][0], t[i], 1e-8);
    worst = std::max(worst, std::abs(rows[i][1] / 0.01 - ratio[i]));
  }
  // Issue 5 item 4: 1e-6 in a/a0 (the table is printed to 9 significant digits).
  EXPECT_LT(worst, 1e-6);
  std::cout << "max |a/a0 - table| = " << worst << "\n";
}

TEST(CliReference, LaplaceJumpIsSigmaOverR) {
  std::string out;
  ASSERT_EQ(synth::run_command(synth::exe() + " reference laplace --radius 0.25 --surface-tension 0.7", &out), 0);
  std::string header;
  const auto rows = synth::parse_csv(out, &header);
  EXPECT_EQ(header, "radius,surface_tension,pressure_jump");
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_DOUBLE_EQ(rows[0][2], 0.7 / 0.25);  // Laplace in 2-D: one principal curvature
}

TEST(CliReference, BadInputExitsWithTwoAndSaysWhy) {
  std::string out;
  EXPECT_EQ(synth::run_command(synth::exe() + " reference laplace --radius -1 --surface-tension 1", &out), 2);
  EXPECT_NE(out.find("radius"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(synth::exe() + " reference laplace --radius 1", &out), 2);
  EXPECT_NE(out.find("--surface-tension"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(synth::exe() +
                                   " reference capillary-wave --density-l 100 --density-k 100 --kinematic-viscosity "
                                   "0.01 --surface-tension 30 --wavelength 1 --amplitude 0.01 --t-end -1",
                               &out),
            2);
  EXPECT_NE(out.find("--t-end"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(synth::exe() + " no-such-command", &out), 2);
}

TEST(CliReference, HelpOnEverySubcommand) {
  for (const char* sub : {"", "metrics", "amplitude", "interface", "extremes", "profile", "vtk", "reference",
                          "reference capillary-wave", "reference laplace", "compare"}) {
    std::string out;
    EXPECT_EQ(synth::run_command(synth::exe() + " " + sub + " --help", &out), 0) << sub;
    EXPECT_NE(out.find("Usage"), std::string::npos) << sub << ": " << out;
  }
  std::string out;
  EXPECT_EQ(synth::run_command(synth::exe() + " --version", &out), 0);
  EXPECT_NE(out.find("mlpgr-postproc"), std::string::npos);
}

}  // namespace
