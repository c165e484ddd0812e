// `mlpgr-postproc profile` (../shared/spec/interfaces.md §1.2) on a synthetic square droplet at rest: a
// two-plateau pressure field (p = 10 inside a circle of radius 0.25, p = 2 outside, i.e. a Laplace jump
// of 8) and constant velocities per phase. Each sample comes from the phase occupying its point, so the
// profile is exactly one plateau or the other, switching within one spacing of the interface.
#include <gtest/gtest.h>

#include <cmath>

#include "synthetic_run.hpp"

namespace {

using mlpgr::Kind;
using mlpgr::Vec2;

constexpr double dx = 1.0 / 40.0;

mlpgr::State droplet(double t, std::int64_t step) {
  auto s = synth::make_state(t, step);
  for (int j = 0; j < 40; ++j) {
    for (int i = 0; i < 40; ++i) {
      const Vec2 x{(i + 0.5) * dx, (j + 0.5) * dx};
      const bool in = (x - Vec2{0.5, 0.5}).norm() < 0.25;
      const auto id = s.particles.add(x, in ? Vec2{1.0, 2.0} : Vec2{3.0, -4.0}, in ? 0 : 1, Kind::fluid);
      s.particles.pressure[id] = in ? 10.0 : 2.0;
    }
  }
  synth::finish(s);
  return s;
}

TEST(ProfileCli, TwoPlateauPressureAndSpeed) {
  synth::TempDir tmp("profile");
  synth::write_case(tmp.path, "droplet", {"drop", "gas"}, dx);
  synth::write_snap(tmp.path, droplet(0.0, 0));
  synth::write_snap(tmp.path, droplet(0.5, 100));
  for (const char* field : {"pressure", "speed"}) {
    std::string out;
    ASSERT_EQ(synth::run_command(synth::exe() + " profile " + tmp.path.string() +
                                     " --time 0.4 --from 0.1,0.5 --to 0.9,0.5 --samples 81 --field " + field,
                                 &out),
              0)
        << out;
    std::string header;
    const auto rows = synth::parse_csv(out, &header);
    EXPECT_EQ(header, "s,x,y,value");
    ASSERT_EQ(rows.size(), 81u);
    const double inside = std::string(field) == "pressure" ? 10.0 : std::sqrt(5.0);
    const double outside = std::string(field) == "pressure" ? 2.0 : 5.0;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const double s = rows[i][0], x = rows[i][1];
      EXPECT_NEAR(s, 0.01 * static_cast<double>(i), 1e-12);
      EXPECT_NEAR(x, 0.1 + s, 1e-12);
      EXPECT_EQ(rows[i][2], 0.5);
      const double r = std::abs(x - 0.5);
      // A constant field per phase is reproduced to rounding by the Shepard average of one phase.
      if (r < 0.25 - dx) {
        EXPECT_NEAR(rows[i][3], inside, 1e-12) << field << " x " << x;
      }
      if (r > 0.25 + dx) {
        EXPECT_NEAR(rows[i][3], outside, 1e-12) << field << " x " << x;
      }
      EXPECT_TRUE(std::abs(rows[i][3] - inside) < 1e-12 || std::abs(rows[i][3] - outside) < 1e-12) << x;
    }
  }
}

TEST(ProfileCli, BadInput) {
  synth::TempDir tmp("profile_bad");
  synth::write_case(tmp.path, "droplet", {"drop", "gas"}, dx);
  synth::write_snap(tmp.path, droplet(0.0, 0));
  const std::string base = synth::exe() + " profile " + tmp.path.string();
  std::string out;
  EXPECT_EQ(synth::run_command(base + " --time 0 --from '0.1;0.5' --to 0.9,0.5", &out), 2);
  EXPECT_NE(out.find("--from: expected X,Y"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(base + " --time 0 --from 0.1,0.5 --to 0.9,0.5 --field vorticity", &out), 2);
  EXPECT_NE(out.find("--field: expected pressure, speed, velocity_x or velocity_y"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(base + " --time 0 --from 0.1,0.5 --to 0.9,0.5 --samples 1", &out), 2);
  EXPECT_EQ(synth::run_command(base + " --time 1 --from 0.1,0.5 --to 0.9,0.5", &out), 2);
  EXPECT_NE(out.find("outside the run"), std::string::npos) << out;
  EXPECT_EQ(synth::run_command(base + " --from 0.1,0.5 --to 0.9,0.5", &out), 2);  // --time is required
}

}  // namespace
