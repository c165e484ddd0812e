// `mlpgr-postproc vtk` (../shared/spec/interfaces.md §1.2): files read back with VTK's own XML reader
// and compared array by array with the snapshots; the writer settings (appended raw binary, zlib,
// UInt64 headers) checked in the file header; the .pvd and .vtp.series list every file with its time.
#include <gtest/gtest.h>
#include <vtkCellArray.h>
#include <vtkDataArray.h>
#include <vtkFieldData.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkXMLPolyDataReader.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "synthetic_run.hpp"

namespace {

using mlpgr::Kind;
using mlpgr::Vec2;

mlpgr::State sample_state(double t, std::int64_t step) {
  auto s = synth::make_state(t, step);
  for (int i = 0; i < 50; ++i) {
    const Vec2 x{0.02 * i, 0.01 * i * i * 0.03 + t};
    const auto k = s.particles.add(x, Vec2{std::sin(i + t), std::cos(3.0 * i)}, static_cast<std::uint8_t>(i % 2),
                                   i < 5 ? Kind::wall : (i < 8 ? Kind::dummy : Kind::fluid));
    s.particles.pressure[k] = 1000.0 * i - t;
    if (i % 7 == 0) s.particles.flags[k] = mlpgr::flag::interface;
  }
  synth::finish(s);
  return s;
}

std::string slurp(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

TEST(VtkCli, ReadBackEqualsSnapshots) {
  synth::TempDir tmp("vtk");
  synth::write_case(tmp.path, "drop", {"gas", "liquid"}, 0.02);
  std::vector<mlpgr::State> states = {sample_state(0.0, 0), sample_state(0.25, 40)};
  std::vector<double> curvature(states[1].particles.size());
  for (std::size_t i = 0; i < curvature.size(); ++i) curvature[i] = 0.5 * static_cast<double>(i) - 3.0;
  synth::write_snap(tmp.path, states[0]);  // no curvature dataset: the array must be 0
  synth::write_snap(tmp.path, states[1], {mlpgr::store::ExtraField::scalar("curvature", curvature)});
  const auto out = tmp.path / "vtk";
  std::string msg;
  ASSERT_EQ(synth::run_command(synth::exe() + " vtk " + tmp.path.string() + " --out " + out.string(), &msg), 0) << msg;

  for (std::size_t k = 0; k < states.size(); ++k) {
    const auto& p = states[k].particles;
    const auto file = out / ("drop_" + mlpgr::store::step_file_name(states[k].step).substr(0, 9) + ".vtp");
    ASSERT_TRUE(std::filesystem::exists(file)) << file;
    const std::string head = slurp(file).substr(0, 400);
    EXPECT_NE(head.find("header_type=\"UInt64\""), std::string::npos) << head;
    EXPECT_NE(head.find("compressor=\"vtkZLibDataCompressor\""), std::string::npos) << head;
    const std::string all = slurp(file);
    EXPECT_NE(all.find("format=\"appended\""), std::string::npos);
    EXPECT_NE(all.find("<AppendedData encoding=\"raw\">"), std::string::npos);

    vtkNew<vtkXMLPolyDataReader> r;
    r->SetFileName(file.string().c_str());
    r->Update();
    vtkPolyData* poly = r->GetOutput();
    const auto n = static_cast<vtkIdType>(p.size());
    ASSERT_EQ(poly->GetNumberOfPoints(), n);
    ASSERT_EQ(poly->GetNumberOfVerts(), n);
    ASSERT_EQ(poly->GetNumberOfCells(), n);
    auto* pd = poly->GetPointData();
    for (const char* name : {"velocity", "pressure", "phase", "kind", "interface", "curvature", "id"}) {
      ASSERT_NE(pd->GetArray(name), nullptr) << name;
    }
    ASSERT_EQ(pd->GetArray("velocity")->GetNumberOfComponents(), 3);
    for (vtkIdType i = 0; i < n; ++i) {
      const auto j = static_cast<std::size_t>(i);
      double x[3];
      poly->GetPoint(i, x);
      EXPECT_EQ(x[0], p.position[j].x());  // doubles round-trip bit for bit
      EXPECT_EQ(x[1], p.position[j].y());
      EXPECT_EQ(x[2], 0.0);
      const double* u = pd->GetArray("velocity")->GetTuple3(i);
      EXPECT_EQ(u[0], p.velocity[j].x());
      EXPECT_EQ(u[1], p.velocity[j].y());
      EXPECT_EQ(u[2], 0.0);
      EXPECT_EQ(pd->GetArray("pressure")->GetTuple1(i), p.pressure[j]);
      EXPECT_EQ(pd->GetArray("phase")->GetTuple1(i), p.phase[j]);
      EXPECT_EQ(pd->GetArray("kind")->GetTuple1(i), static_cast<int>(p.kind[j]));
      EXPECT_EQ(pd->GetArray("interface")->GetTuple1(i), (p.flags[j] & mlpgr::flag::interface) ? 1.0 : 0.0);
      EXPECT_EQ(pd->GetArray("curvature")->GetTuple1(i), k == 0 ? 0.0 : curvature[j]);
      EXPECT_EQ(pd->GetArray("id")->GetTuple1(i), static_cast<double>(p.id[j]));
    }
    auto* tv = poly->GetFieldData()->GetArray("TimeValue");
    ASSERT_NE(tv, nullptr);
    EXPECT_EQ(tv->GetTuple1(0), states[k].time);
  }

  const std::string pvd = slurp(out / "drop.pvd");
  EXPECT_NE(pvd.find("type=\"Collection\""), std::string::npos);
  EXPECT_NE(pvd.find("timestep=\"0\" group=\"\" part=\"0\" file=\"drop_000000000.vtp\""), std::string::npos) << pvd;
  EXPECT_NE(pvd.find("timestep=\"0.25\" group=\"\" part=\"0\" file=\"drop_000000040.vtp\""), std::string::npos) << pvd;
  const auto series = nlohmann::json::parse(slurp(out / "drop.vtp.series"));
  EXPECT_EQ(series["file-series-version"], "1.0");
  ASSERT_EQ(series["files"].size(), 2u);
  EXPECT_EQ(series["files"][1]["name"], "drop_000000040.vtp");
  EXPECT_EQ(series["files"][1]["time"].get<double>(), 0.25);
}

TEST(VtkCli, DamagedRunWritesNothing) {
  synth::TempDir tmp("vtk_bad");
  synth::write_case(tmp.path, "drop", {"gas", "liquid"}, 0.02);
  synth::write_snap(tmp.path, sample_state(0.0, 0));
  synth::write_snap(tmp.path, sample_state(0.1, 5));
  const auto bad = tmp.path / "snapshots" / mlpgr::store::step_file_name(5);
  std::filesystem::resize_file(bad, 100);
  const auto out = tmp.path / "vtk";
  std::string msg;
  EXPECT_EQ(synth::run_command(synth::exe() + " vtk " + tmp.path.string() + " --out " + out.string(), &msg), 2);
  EXPECT_NE(msg.find(bad.string()), std::string::npos) << msg;
  EXPECT_FALSE(std::filesystem::exists(out));
}

}  // namespace
