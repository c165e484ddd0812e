// `mlpgr-postproc plot` (../shared/spec/interfaces.md §1.2): every kind of figure is made from synthetic
// CSVs (and, for Rayleigh-Taylor particles, a synthetic run) and is a PNG file; missing inputs exit 2.
// What the figures look like was checked by eye (docs/postproc.md); this test checks they are made.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "synthetic_run.hpp"

namespace {

bool is_png(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  char sig[8] = {};
  f.read(sig, 8);
  return f && std::string(sig + 1, 3) == "PNG" && std::filesystem::file_size(p) > 5000;
}

TEST(PlotCli, EveryKindMakesItsPngs) {
  synth::TempDir tmp("plot");
  const auto d = tmp.path;
  {
    std::ofstream m(d / "m.csv");
    m << "time,area,centroid_x,centroid_y,velocity_x,velocity_y,circularity,max_speed\n";
    for (int i = 0; i <= 30; ++i) {
      const double t = 0.1 * i;
      m << t << ",0.19,0.5," << 0.5 + 0.2 * t << ",0," << 0.24 * (1 - std::exp(-3 * t)) << ","
        << 1 - 0.1 * std::sin(t) << "," << 1e-3 * std::exp(-t) << "\n";
    }
    std::ofstream p(d / "p.csv");
    p << "s,x,y,value\n";
    for (int i = 0; i <= 50; ++i) p << 0.02 * i << "," << 0.02 * i << ",0.5," << (std::abs(0.02 * i - 0.5) < 0.25 ? 10 : 2) << "\n";
    std::ofstream e(d / "e.csv");
    e << "time,y_min,y_max\n";
    for (int i = 0; i <= 20; ++i) e << 0.1 * i << "," << 2 - 0.05 * i * i / 4 << "," << 2 + 0.02 * i * i / 4 << "\n";
  }
  std::string out;
  ASSERT_EQ(synth::run_command(synth::exe() + " reference capillary-wave --density-l 100 --density-k 100 "
                                              "--kinematic-viscosity 0.01 --surface-tension 30 --wavelength 1 "
                                              "--amplitude 0.01 --t-end 4 --out " + (d / "ref.csv").string(),
                               &out),
            0);
  {
    std::ofstream a(d / "a.csv");
    a << "time,elevation,amplitude\n";
    for (int i = 0; i <= 40; ++i) a << 0.1 * i << ",0.5," << 0.01 * std::cos(6.1 * 0.1 * i) * std::exp(-0.3 * 0.1 * i) << "\n";
  }
  const std::string base = synth::exe() + " plot ";
  const auto png = d / "png";
  ASSERT_EQ(synth::run_command(base + "bubble --metrics " + (d / "m.csv").string() + " --reference " +
                                   MLPGR_SHARED_DIR + "/reference/hysing_c1g3l4.txt --out " + png.string(), &out), 0)
      << out;
  ASSERT_EQ(synth::run_command(base + "capillary-wave --amplitude " + (d / "a.csv").string() + " --reference " +
                                   (d / "ref.csv").string() + " --out " + png.string(), &out), 0)
      << out;
  ASSERT_EQ(synth::run_command(base + "droplet --profile " + (d / "p.csv").string() + " --jump 8 --metrics " +
                                   (d / "m.csv").string() + " --out " + png.string(), &out), 0)
      << out;
  // Particles for the Rayleigh-Taylor panel: a two-phase lattice.
  synth::write_case(d / "run", "rt", {"heavy", "light"}, 0.05);
  auto s = synth::make_state(0.5, 3);
  for (int j = 0; j < 20; ++j)
    for (int i = 0; i < 20; ++i) s.particles.add(mlpgr::Vec2{0.05 * i, 0.05 * j}, mlpgr::Vec2::Zero(), j > 10 ? 0 : 1,
                                                 mlpgr::Kind::fluid);
  synth::finish(s);
  synth::write_snap(d / "run", s);
  ASSERT_EQ(synth::run_command(base + "rayleigh-taylor --extremes " + (d / "e.csv").string() + " --run " +
                                   (d / "run").string() + " --times 0.5 --out " + png.string(), &out), 0)
      << out;
  for (const char* f : {"bubble_centroid.png", "bubble_rise_velocity.png", "bubble_circularity.png",
                        "capillary_wave_amplitude.png", "droplet_pressure_profile.png", "droplet_max_speed.png",
                        "rayleigh_taylor_tips.png", "rayleigh_taylor_particles.png"}) {
    EXPECT_TRUE(is_png(png / f)) << f;
  }
  if (const char* keep = std::getenv("MLPGR_KEEP_PLOTS")) {
    std::filesystem::copy(png, keep, std::filesystem::copy_options::recursive | std::filesystem::copy_options::overwrite_existing);
  }
  // Missing inputs.
  EXPECT_EQ(synth::run_command(base + "bubble --out " + png.string(), &out), 2);
  EXPECT_NE(out.find("--metrics: required"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(base + "bubble --metrics " + (d / "none.csv").string() + " --out " + png.string(), &out), 2);
  EXPECT_EQ(synth::run_command(base + "pie --out " + png.string(), &out), 2);
}

}  // namespace
