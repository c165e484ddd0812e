// Two-phase smoke cases of issue 6, run as a user would: `mlpgr-runner run` on the manifests of
// cases/ (coarsened with --set), measured with `mlpgr-postproc`. The full-resolution runs are in
// scripts/validate.sh; the tolerances here are those of ../shared/spec/validation.md where the
// coarse case can meet them, and say so where they are the coarse case's own.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "../common/temp_dir.hpp"

namespace {

namespace fs = std::filesystem;

fs::path bin(const std::string& name) { return fs::canonical("/proc/self/exe").parent_path().parent_path() / "bin" / name; }

fs::path case_file(const std::string& name) { return fs::path(MLPGR_SOURCE_DIR) / "cases" / (name + ".json"); }

using test_common::TempDir;

/// Runs a command; its stdout, and the exit status in `status`.
std::string run(const std::string& cmd, int& status) {
  std::string out;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) throw std::runtime_error("popen failed: " + cmd);
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p) != nullptr) out += buf;
  status = ::pclose(p);
  return out;
}

std::string run_ok(const std::string& cmd) {
  int status = 0;
  std::string out = run(cmd, status);
  EXPECT_EQ(status, 0) << cmd;
  return out;
}

/// A CSV with a header row as columns by name.
struct Csv {
  std::vector<std::string> names;
  std::vector<std::vector<double>> rows;
  [[nodiscard]] std::size_t col(const std::string& n) const {
    for (std::size_t k = 0; k < names.size(); ++k) {
      if (names[k] == n) return k;
    }
    throw std::runtime_error("no column " + n);
  }
};

Csv parse_csv(const std::string& text) {
  Csv c;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) cells.push_back(cell);
    if (c.names.empty()) {
      c.names = cells;
      continue;
    }
    std::vector<double> r;
    for (const auto& x : cells) r.push_back(std::strtod(x.c_str(), nullptr));
    c.rows.push_back(r);
  }
  return c;
}

Csv read_csv(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return parse_csv(s.str());
}

/// Single-quoted for the shell (appends: GCC 12 warns falsely on "'" + s + "'" under -O2).
std::string q(const fs::path& p) {
  std::string s(1, '\'');
  s.append(p.string());
  s.push_back('\'');
  return s;
}

}  // namespace

// validation.md / issue 6: the two fluids at rest under gravity, density ratios 1.8 and 10, after
// 1000 steps: max speed below 1e-6 sqrt(gH), pressure the exact piecewise-linear profile within
// 0.5 % (sampled by `mlpgr-postproc profile` along x = 0.5). dx = 1/20 here (the manifest: 1/40).
TEST(TwoLayerHydrostatic, AtRestWithExactPiecewiseLinearPressureAfter1000Steps) {
  for (const double ratio : {1.8, 10.0}) {
    TempDir tmp("two-layer");
    const double dx = 0.05, g = 1.0, height = 1.0, rho_light = 1.0;
    const double dt = 0.125 * dx * dx / 0.01;  // the viscous limit decides (nu = 0.01)
    const double end = 1000 * dt;
    std::ostringstream cmd;
    cmd << q(bin("mlpgr-runner")) << " run " << q(case_file("two-layer-hydrostatic")) << " --out " << q(tmp / "run")
        << " --quiet --threads 2 --set fluids.heavy.density=" << ratio << " --set particles.spacing=" << dx
        << " --set time.end=" << end << " --set output.snapshot_interval=" << end;
    run_ok(cmd.str());
    const Csv h = read_csv(tmp / "run" / "history.csv");
    ASSERT_FALSE(h.rows.empty());
    EXPECT_EQ(h.rows.back()[h.col("step")], 1000);
    double max_speed = 0.0;
    for (const auto& r : h.rows) max_speed = std::max(max_speed, r[h.col("max_speed")]);
    std::ostringstream pc;
    pc << q(bin("mlpgr-postproc")) << " profile " << q(tmp / "run") << " --time " << end << " --from 0.5," << dx
       << " --to 0.5," << (height - dx) << " --samples 73";
    const Csv prof = parse_csv(run_ok(pc.str()));
    ASSERT_EQ(prof.rows.size(), 73u);
    double worst = 0.0;
    for (const auto& r : prof.rows) {
      const double y = r[prof.col("y")];
      const double exact = y >= 0.5 ? rho_light * g * (height - y) : rho_light * g * 0.5 + ratio * g * (0.5 - y);
      worst = std::max(worst, std::abs(r[prof.col("value")] - exact) / exact);
    }
    std::printf("two-layer hydrostatic, density ratio %g, dx = 1/20, 1000 steps: max speed / sqrt(gH) %.3e, "
                "max relative pressure error on the profile %.3e\n",
                ratio, max_speed / std::sqrt(g * height), worst);
    EXPECT_LT(max_speed, 1e-6 * std::sqrt(g * height));
    EXPECT_LT(worst, 0.005);
  }
}

// rayleigh-taylor-linear coarsened to dx = 1/40 (validation.md asks 1/80, where scripts/validate.sh
// measures it: n = 1.1467, +0.18 %). The coarse case's own tolerance: the rate fitted over
// 0.2 <= t <= 1.2 within 15 % of 1.14463 (measured 1.0199, -10.9 %, at 1/40).
TEST(RayleighTaylorLinear, GrowthRateAtCoarseResolution) {
  TempDir tmp("rt-linear");
  std::ostringstream cmd;
  cmd << q(bin("mlpgr-runner")) << " run " << q(case_file("rayleigh-taylor-linear")) << " --out " << q(tmp / "run")
      << " --quiet --threads 2 --set particles.spacing=0.025 --set time.end=1.25 --set output.snapshot_interval=0.025";
  run_ok(cmd.str());
  run_ok(q(bin("mlpgr-postproc")) + " amplitude " + q(tmp / "run") + " --x 0.25 --out " + q(tmp / "amp.csv"));
  const Csv fit = parse_csv(run_ok(q(bin("mlpgr-postproc")) + " growth " + q(tmp / "amp.csv") + " --from 0.2 --to 1.2"));
  ASSERT_EQ(fit.rows.size(), 1u);
  const double rate = fit.rows[0][fit.col("rate")];
  std::printf("rayleigh-taylor-linear, dx = 1/40: growth rate %.5f (exact viscous 1.14463, error %+.2f %%)\n", rate,
              100.0 * (rate / 1.14463 - 1.0));
  EXPECT_NEAR(rate, 1.14463, 0.15 * 1.14463);
}

// rayleigh-taylor coarsened: 30 x 60 and 40 x 80 particles to t = 1 (validation.md runs 60 x 120
// and 120 x 240 to t = 5; scripts/validate.sh). Both runs finish, the spike falls and the bubble
// rises from the initial +-0.15, and validation.md's convergence criterion holds between the two:
// the tip heights at t = 1 differ by less than 0.05.
TEST(RayleighTaylor, CoarseRunsToTimeOneWithConvergingTips) {
  double tips[2][2] = {};
  int k = 0;
  for (const double dx : {1.0 / 30, 1.0 / 40}) {
    TempDir tmp("rt");
    std::ostringstream cmd;
    cmd << q(bin("mlpgr-runner")) << " run " << q(case_file("rayleigh-taylor")) << " --out " << q(tmp / "run")
        << " --quiet --threads 2 --set particles.spacing=" << dx
        << " --set time.end=1.0 --set output.snapshot_interval=0.5";
    // Measured with the manifest's remeshing every 5 steps, spike / bubble tips at t = 1: 20 x 40
    // 0.771 / 1.220, 30 x 60 0.772 / 1.250, 40 x 80 0.778 / 1.223, 60 x 120 0.778 / 1.223 (without
    // remeshing 20 x 40 gave 0.709 against 0.773 at 30 x 60 and 0.760 at 60 x 120).
    run_ok(cmd.str());
    const Csv e = parse_csv(run_ok(q(bin("mlpgr-postproc")) + " extremes " + q(tmp / "run")));
    ASSERT_EQ(e.rows.size(), 3u);
    // The interface layer sits on lattice points of the heavy fluid, within a spacing of the curve.
    EXPECT_NEAR(e.rows[0][e.col("y_min")], 0.85, dx);
    EXPECT_NEAR(e.rows[0][e.col("y_max")], 1.15, dx);
    EXPECT_NEAR(e.rows[2][e.col("time")], 1.0, 1e-9);
    tips[k][0] = e.rows[2][e.col("y_min")];
    tips[k][1] = e.rows[2][e.col("y_max")];
    std::printf("rayleigh-taylor, dx = %.4f, t = 1: spike tip %.4f, bubble tip %.4f\n", dx, tips[k][0], tips[k][1]);
    EXPECT_LT(tips[k][0], 0.85 - 0.05);
    EXPECT_GT(tips[k][1], 1.15 + 0.03);
    ++k;
  }
  EXPECT_LT(std::abs(tips[0][0] - tips[1][0]), 0.05);
  EXPECT_LT(std::abs(tips[0][1] - tips[1][1]), 0.05);
}

// The jump conditions matter: a capillary wave with a viscosity jump (both fluids nu = 0.05, the
// upper one ten times lighter, so mu 5 below and 0.5 above; Prosperetti's solution holds for equal
// kinematic viscosities and any densities) at 32 points per wavelength to t = 1.64 (omega_0 t = 13.5
// with omega_0 = sqrt(sigma k^3 / (rho_l + rho_k)) = 8.22), once with the high-viscosity condition
// (Eq. 14 and the normal viscous stress jump) and once with the low-viscosity one. If the interface rows were plain
// continuity the two would coincide; they must differ by more than 5 % of a0 somewhere, the
// high-viscosity run must be within 2 % (relative L2) of Prosperetti and at most half the
// low-viscosity run's error. Measured: HV 0.0039, LV 0.0404, max |a_HV - a_LV| = 8.4 % of a0, with
// the manifest's curvature fit radius of 2.5 dx (3.5 dx before 2026-12-18: HV 0.0068, LV 0.0378).
// (With equal densities, hence no viscosity jump, the two conditions differ by 0.3 % of a0.)
TEST(JumpCondition, HighAndLowViscosityDifferAndHighIsCloserToProsperetti) {
  TempDir tmp("hv-lv");
  const std::string pp = q(bin("mlpgr-postproc"));
  run_ok(pp + " reference capillary-wave --density-l 100 --density-k 10 --kinematic-viscosity 0.05 "
              "--surface-tension 30 --wavelength 1 --amplitude 0.01 --t-end 1.64 --dt 0.01 --out " +
         q(tmp / "ref.csv"));
  double l2[2] = {};
  std::vector<double> amp[2];
  int k = 0;
  for (const std::string jc : {"high-viscosity", "low-viscosity"}) {
    std::ostringstream cmd;
    cmd << q(bin("mlpgr-runner")) << " run " << q(case_file("capillary-wave")) << " --out " << q(tmp / jc)
        << " --quiet --threads 2 --set particles.spacing=0.03125 --set fluids.lower.kinematic_viscosity=0.05"
        << " --set fluids.upper.kinematic_viscosity=0.05 --set fluids.upper.density=10"
        << " --set method.jump_condition=" << jc << " --set time.end=1.64 --set output.snapshot_interval=0.02";
    run_ok(cmd.str());
    run_ok(pp + " amplitude " + q(tmp / jc) + " --x 0.25 --out " + q(tmp / (jc + ".csv")));
    const Csv c = parse_csv(run_ok(pp + " compare " + q(tmp / (jc + ".csv")) + " --reference " + q(tmp / "ref.csv") +
                                   " --column amplitude --scale 0.01"));
    ASSERT_EQ(c.rows.size(), 1u);
    l2[k] = c.rows[0][c.col("relative_l2_error")];
    const Csv a = read_csv(tmp / (jc + ".csv"));
    for (const auto& r : a.rows) amp[k].push_back(r[a.col("amplitude")]);
    ++k;
  }
  ASSERT_EQ(amp[0].size(), amp[1].size());
  double diff = 0.0;
  for (std::size_t i = 0; i < amp[0].size(); ++i) diff = std::max(diff, std::abs(amp[0][i] - amp[1][i]));
  std::printf("capillary wave, density ratio 10, nu = 0.05, 32 per wavelength, t <= 1.64: relative L2 HV %.4f, "
              "LV %.4f; max |a_HV - a_LV| / a0 = %.4f\n",
              l2[0], l2[1], diff / 0.01);
  EXPECT_GT(diff, 0.05 * 0.01);
  EXPECT_LT(l2[0], 0.02);
  EXPECT_LT(l2[0], 0.5 * l2[1]);
}

// At equal densities and viscosities the two jump conditions are the same continuous problem
// (Eq. 14 and the normal viscous stress jump vanish), so at 128 points per wavelength, where the
// conforming layout's interface row wanders +-1.3 dx across the lattice rows, the high-viscosity
// run must follow the low-viscosity one. Before its one-sided stencils widened (viscous.hpp) it
// did not: max speed 1.28 at step 8 (t = 0.004) against 0.0014, and it failed at t = 0.042.
// Measured since, to t = 0.02 (40 steps): 0.00691 and 0.00690 at the end, at most 0.14 % apart.
// Bound: within 5 % of the low-viscosity run at every step.
TEST(JumpCondition, HighViscosityFollowsLowViscosityAt128PerWavelength) {
  TempDir tmp("hv-128");
  Csv h[2];
  int k = 0;
  for (const std::string jc : {"high-viscosity", "low-viscosity"}) {
    std::ostringstream cmd;
    cmd << q(bin("mlpgr-runner")) << " run " << q(case_file("capillary-wave")) << " --out " << q(tmp / jc)
        << " --quiet --threads 2 --set particles.spacing=0.0078125 --set method.jump_condition=" << jc
        << " --set time.end=0.02 --set output.snapshot_interval=0.02";
    run_ok(cmd.str());
    h[k++] = read_csv(tmp / jc / "history.csv");
  }
  ASSERT_EQ(h[0].rows.size(), h[1].rows.size());
  ASSERT_GT(h[0].rows.size(), 30u);
  const std::size_t c = h[0].col("max_speed");
  double worst = 0.0;
  for (std::size_t r = 1; r < h[0].rows.size(); ++r) {
    worst = std::max(worst, std::abs(h[0].rows[r][c] / h[1].rows[r][c] - 1.0));
  }
  std::printf("capillary wave, 128 per wavelength, nu = 0.01, t <= 0.02: max speed HV %.5f, LV %.5f at the end; "
              "largest relative difference %.4f\n",
              h[0].rows.back()[c], h[1].rows.back()[c], worst);
  EXPECT_LT(worst, 0.05);
}

// A resumed two-phase run equals an uninterrupted one (the interface flags, wall phases and the
// second pressures are part of the checkpoint): rayleigh-taylor at 30 x 60 to t = 1, once straight
// through and once stopped by SIGTERM after its fifth step and resumed; every history column but
// the wall-clock ones must agree exactly. (A --max-wall 1 stop was not reliable: with the faster
// solver the whole run sometimes took less than a second.)
// Interrupts `base + out` by SIGTERM once history.csv has a header and `rows` steps (exit 75, a
// checkpoint at a step boundary), resumes it, and compares its history with an uninterrupted run's.
void expect_resume_equals_straight(const TempDir& tmp, const std::string& base, int rows,
                                   const std::vector<std::string>& columns) {
  run_ok(base + q(tmp / "straight"));
  const std::string history = q(tmp / "resumed" / "history.csv");
  {
    std::ofstream script(tmp / "interrupt.sh");
    script << base << q(tmp / "resumed") << " &\npid=$!\n"
           << "while kill -0 $pid 2>/dev/null && ! { [ -f " << history << " ] && [ $(wc -l < " << history
           << ") -ge " << rows + 2 << " ]; }; do sleep 0.02; done\n"
           << "kill -TERM $pid\nwait $pid\n";
  }
  int status = 0;
  run("bash " + q(tmp / "interrupt.sh"), status);
  ASSERT_TRUE(WIFEXITED(status));
  ASSERT_EQ(WEXITSTATUS(status), 75) << "the run was expected to stop on SIGTERM with a checkpoint";
  run_ok(q(bin("mlpgr-runner")) + " resume " + q(tmp / "resumed") + " --quiet --threads 2");
  const Csv a = read_csv(tmp / "straight" / "history.csv");
  const Csv b = read_csv(tmp / "resumed" / "history.csv");
  ASSERT_EQ(a.rows.size(), b.rows.size());
  ASSERT_GT(a.rows.size(), 10u);
  for (const std::string& name : columns) {
    const std::size_t ca = a.col(name), cb = b.col(name);
    for (std::size_t r = 0; r < a.rows.size(); ++r) {
      ASSERT_EQ(a.rows[r][ca], b.rows[r][cb]) << name << " differs at row " << r;
    }
  }
}

// The bubble manifest to t = 0.2 with `sets` (--set options), interrupted after 7 steps and resumed,
// against its uninterrupted run: every history column but the wall-clock ones.
void expect_bubble_resume_equals_straight(const char* name, const std::string& sets) {
  TempDir tmp(name);
  const std::string base = q(bin("mlpgr-runner")) + " run " + q(case_file("bubble-hysing-tc1")) +
                           " --quiet --threads 2 " + sets +
                           " --set output.snapshot_interval=0.1 --set time.end=0.2 --out ";
  expect_resume_equals_straight(tmp, base, 7,
                                {"step", "time", "dt", "max_speed", "kinetic_energy", "area_gas",
                                 "area_liquid", "solver_iterations", "solver_residual"});
}

TEST(TwoPhaseResume, ResumedRunEqualsUninterruptedRun) {
  TempDir tmp("rt-resume");
  const std::string base = q(bin("mlpgr-runner")) + " run " + q(case_file("rayleigh-taylor")) +
                           " --quiet --threads 2 --set particles.spacing=0.03333333333333333"
                           " --set output.snapshot_interval=0.25 --set time.end=1.0 --out ";
  expect_resume_equals_straight(tmp, base, 5,
                                {"step", "time", "dt", "max_speed", "kinetic_energy", "area_heavy", "area_light",
                                 "solver_iterations", "solver_residual"});
}

// The same with the bubble's two-phase remeshing at a travel of 0.3 spacings (about every 3 steps
// there: the fluid particles change in number and identity), interrupted after 7 steps; the travel
// since the last remeshing goes through the checkpoint.
TEST(TwoPhaseResume, ResumedRunEqualsUninterruptedRunWithRemeshing) {
  expect_bubble_resume_equals_straight("bubble-resume", "--set method.remesh_travel=0.3");
}

// The same with the multigrid hierarchy remapped after a remeshing (method.preconditioner_remap),
// remeshing every 5 steps as in the manifest: built in step 1, remapped in step 6, so the checkpoint
// after step 7 holds the build's positions and the remap (its matrix and origins), and the resumed
// run must remap the same hierarchy (docs/method.md §3).
TEST(TwoPhaseResume, ResumedRunEqualsUninterruptedRunWithTheHierarchyRemapped) {
  expect_bubble_resume_equals_straight("bubble-resume-remap", "--set method.preconditioner_remap=true");
}

// The same with the implicit viscous term (method.viscous_term, docs/method.md §1) at twice the
// capillary step: its q (State::pressure_acceleration) goes through the checkpoint and through the
// remeshings.
TEST(TwoPhaseResume, ResumedRunEqualsUninterruptedRunWithTheImplicitViscousTerm) {
  expect_bubble_resume_equals_straight(
      "bubble-resume-implicit",
      "--set method.remesh_travel=0.3 --set method.viscous_term=implicit --set time.capillary_factor=2");
}

// Square droplet (validation.md, seed §4.1) at 40 per edge (the manifest: 80) to t = 300: it relaxes
// to the Laplace circle, R = 2 / sqrt(pi). The interface layer's mean distance from the droplet's
// centroid within 0.5 % of R (measured +0.29 %), the plateau pressure jump along y = 2 within 6 %
// of sigma / R (measured -2.1 %; the acceptance, 2 %, is at 80 per edge), and the max speed of the
// last snapshot below 2e-3 (measured 2.8e-4; the manifest's shifting on since 2026-12-18, before
// it -0.03 %, -3.6 % and 6e-4).
TEST(SquareDroplet, RelaxesToTheLaplaceCircleAt40PerEdge) {
  TempDir tmp("droplet");
  const std::string pp = q(bin("mlpgr-postproc"));
  run_ok(q(bin("mlpgr-runner")) + " run " + q(case_file("square-droplet")) + " --out " + q(tmp / "run") +
         " --quiet --threads 2 --set particles.spacing=0.1 --set output.snapshot_interval=50");
  const double radius = 2.0 / std::sqrt(std::numbers::pi), jump = 1.0 / radius;
  // Interface layer radius about the droplet's centroid at t = 300.
  const Csv m = parse_csv(run_ok(pp + " metrics " + q(tmp / "run") + " --fluid droplet"));
  ASSERT_FALSE(m.rows.empty());
  const auto& last = m.rows.back();
  EXPECT_NEAR(last[m.col("time")], 300.0, 1e-9);
  const double cx = last[m.col("centroid_x")], cy = last[m.col("centroid_y")];
  const Csv itf = parse_csv(run_ok(pp + " interface " + q(tmp / "run") + " --time 300"));
  double sum = 0.0;
  for (const auto& r : itf.rows) sum += std::hypot(r[itf.col("x")] - cx, r[itf.col("y")] - cy);
  const double mean_radius = sum / static_cast<double>(itf.rows.size());
  // Plateaus of the pressure along y = 2 from the centre outwards, 1.5 dx clear of x = 2 + R.
  const Csv prof = parse_csv(run_ok(pp + " profile " + q(tmp / "run") + " --time 300 --from 2,2 --to 4,2 --samples 201"));
  double in = 0.0, out = 0.0;
  int n_in = 0, n_out = 0;
  for (const auto& r : prof.rows) {
    const double x = r[prof.col("x")];
    if (x < 2.0 + radius - 0.15) {
      in += r[prof.col("value")];
      ++n_in;
    } else if (x > 2.0 + radius + 0.15) {
      out += r[prof.col("value")];
      ++n_out;
    }
  }
  ASSERT_GT(n_in, 0);
  ASSERT_GT(n_out, 0);
  const double measured_jump = in / n_in - out / n_out;
  std::printf("square droplet, 40 per edge, t = 300: layer radius %.5f (R = %.5f, %+.2f %%), jump %.4f (%.4f, %+.2f %%), "
              "max speed %.2e\n",
              mean_radius, radius, 100.0 * (mean_radius / radius - 1.0), measured_jump, jump,
              100.0 * (measured_jump / jump - 1.0), last[m.col("max_speed")]);
  EXPECT_NEAR(mean_radius, radius, 0.005 * radius);
  EXPECT_NEAR(measured_jump, jump, 0.06 * jump);
  EXPECT_LT(last[m.col("max_speed")], 2e-3);
}

// Rising bubble (Hysing et al. 2009, test case 1; validation.md) at dx = 1/40, the manifest's
// coarsest resolution (acceptance is at 1/80), over the whole benchmark, t = 0 to 3: the run must not
// fail, and the benchmark quantities from `mlpgr-postproc metrics` (on the closed polygon through the
// interface particles, in every snapshot) against Hysing's (TP2D, the values of validation.md):
// centroid y(3) within 1 % (measured +0.22 %), max rise velocity within 5 % (largest snapshot:
// +2.65 %) and its time within 0.1 (+0.013), min circularity within 2 % (+0.67 %; before the
// polygons, the perimeter's smoothing over 3.75 dx gave +1.43 %).
// The centroid also follows the MooNMD curve of ../shared/reference within 1 % at t = 0.5, 1, 2.
TEST(RisingBubble, HysingQuantitiesToT3AtDx1Over40) {
  const fs::path ref_file = fs::path(MLPGR_SOURCE_DIR) / ".." / "shared" / "reference" / "hysing_c1g3l4.txt";
  if (!fs::exists(ref_file)) GTEST_SKIP() << "no " << ref_file;
  std::vector<double> rt, ry;
  {
    std::ifstream f(ref_file);
    double t, zero, circ, yc, v;
    while (f >> t >> zero >> circ >> yc >> v) {
      rt.push_back(t);
      ry.push_back(yc);
    }
  }
  ASSERT_GT(rt.size(), 100u);
  const auto hysing = [&](double t) {
    std::size_t k = 1;
    while (k + 1 < rt.size() && rt[k] < t) ++k;
    const double s = (t - rt[k - 1]) / (rt[k] - rt[k - 1]);
    return ry[k - 1] + s * (ry[k] - ry[k - 1]);
  };
  TempDir tmp("bubble");
  const std::string pp = q(bin("mlpgr-postproc"));
  run_ok(q(bin("mlpgr-runner")) + " run " + q(case_file("bubble-hysing-tc1")) + " --out " + q(tmp / "run") +
         " --quiet --threads 2");
  const Csv m = parse_csv(run_ok(pp + " metrics " + q(tmp / "run") + " --fluid gas"));
  ASSERT_FALSE(m.rows.empty());
  ASSERT_NEAR(m.rows.back()[m.col("time")], 3.0, 1e-9);
  // Every snapshot measured on the closed interface polygon (the chaining held on the evolving bubble).
  for (const auto& r : m.rows) EXPECT_EQ(r[m.col("from_interface")], 1.0) << "t = " << r[m.col("time")];
  for (const double t : {0.5, 1.0, 2.0}) {
    std::size_t best = 0;
    for (std::size_t k = 0; k < m.rows.size(); ++k) {
      if (std::abs(m.rows[k][m.col("time")] - t) < std::abs(m.rows[best][m.col("time")] - t)) best = k;
    }
    const double tk = m.rows[best][m.col("time")], y = m.rows[best][m.col("centroid_y")], ref = hysing(tk);
    std::printf("bubble dx = 1/40: centroid y(%.4f) = %.4f, MooNMD %.4f (%+.2f %%)\n", tk, y, ref,
                100.0 * (y / ref - 1.0));
    EXPECT_NEAR(y, ref, 0.01 * ref);
  }
  std::size_t iv = 0, ic = 0;
  for (std::size_t k = 0; k < m.rows.size(); ++k) {
    if (m.rows[k][m.col("velocity_y")] > m.rows[iv][m.col("velocity_y")]) iv = k;
    if (m.rows[k][m.col("circularity")] < m.rows[ic][m.col("circularity")]) ic = k;
  }
  const double y3 = m.rows.back()[m.col("centroid_y")], vmax = m.rows[iv][m.col("velocity_y")],
               tv = m.rows[iv][m.col("time")], cmin = m.rows[ic][m.col("circularity")];
  std::printf("bubble dx = 1/40: y(3) %.4f (%+.2f %%), max rise velocity %.4f (%+.2f %%) at t = %.3f (%+.3f), "
              "min circularity %.4f (%+.2f %%) at t = %.3f\n",
              y3, 100.0 * (y3 / 1.0813 - 1.0), vmax, 100.0 * (vmax / 0.2417 - 1.0), tv, tv - 0.9213, cmin,
              100.0 * (cmin / 0.9013 - 1.0), m.rows[ic][m.col("time")]);
  EXPECT_NEAR(y3, 1.0813, 0.01 * 1.0813);
  EXPECT_NEAR(vmax, 0.2417, 0.05 * 0.2417);
  EXPECT_NEAR(tv, 0.9213, 0.1);
  EXPECT_NEAR(cmin, 0.9013, 0.02 * 0.9013);
}
