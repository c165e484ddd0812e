#include "vtk_out.hpp"

#include <vtkCellArray.h>
#include <vtkDoubleArray.h>
#include <vtkFieldData.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkTypeInt64Array.h>
#include <vtkUnsignedCharArray.h>
#include <vtkXMLPolyDataWriter.h>

#include <fstream>
#include <limits>
#include <sstream>

#include "mlpgr/errors.hpp"

namespace mlpgr::postproc {

namespace fs = std::filesystem;

void write_vtp(const fs::path& path, const store::Snapshot& s) {
  const auto n = static_cast<vtkIdType>(s.size());
  vtkNew<vtkPoints> points;
  points->SetDataTypeToDouble();
  points->SetNumberOfPoints(n);
  vtkNew<vtkCellArray> verts;
  verts->AllocateExact(n, n);
  for (vtkIdType i = 0; i < n; ++i) {
    const auto& p = s.position[static_cast<std::size_t>(i)];
    points->SetPoint(i, p.x(), p.y(), 0.0);
    verts->InsertNextCell(1, &i);
  }
  vtkNew<vtkPolyData> poly;
  poly->SetPoints(points);
  poly->SetVerts(verts);

  auto scalar = [&](const char* name, auto get) {
    vtkNew<vtkDoubleArray> a;
    a->SetName(name);
    a->SetNumberOfValues(n);
    for (vtkIdType i = 0; i < n; ++i) a->SetValue(i, get(static_cast<std::size_t>(i)));
    poly->GetPointData()->AddArray(a);
  };
  auto bytes = [&](const char* name, auto get) {
    vtkNew<vtkUnsignedCharArray> a;
    a->SetName(name);
    a->SetNumberOfValues(n);
    for (vtkIdType i = 0; i < n; ++i) a->SetValue(i, get(static_cast<std::size_t>(i)));
    poly->GetPointData()->AddArray(a);
  };
  {
    vtkNew<vtkDoubleArray> v;
    v->SetName("velocity");
    v->SetNumberOfComponents(3);
    v->SetNumberOfTuples(n);
    for (vtkIdType i = 0; i < n; ++i) {
      const auto& u = s.velocity[static_cast<std::size_t>(i)];
      v->SetTuple3(i, u.x(), u.y(), 0.0);
    }
    poly->GetPointData()->AddArray(v);
  }
  scalar("pressure", [&](std::size_t i) { return s.pressure[i]; });
  bytes("phase", [&](std::size_t i) { return s.phase[i]; });
  bytes("kind", [&](std::size_t i) { return static_cast<unsigned char>(s.kind[i]); });
  bytes("interface", [&](std::size_t i) { return s.interface[i]; });
  const auto* curv = s.find_extra("curvature");
  if (curv != nullptr && curv->components == 1) {
    scalar("curvature", [&](std::size_t i) { return curv->values[i]; });
  } else {
    scalar("curvature", [](std::size_t) { return 0.0; });
  }
  {
    vtkNew<vtkTypeInt64Array> ids;
    ids->SetName("id");
    ids->SetNumberOfValues(n);
    for (vtkIdType i = 0; i < n; ++i) ids->SetValue(i, s.id[static_cast<std::size_t>(i)]);
    poly->GetPointData()->AddArray(ids);
  }
  for (const auto& e : s.extra) {
    if (e.name == "curvature" && e.components == 1) continue;
    vtkNew<vtkDoubleArray> a;
    a->SetName(e.name.c_str());
    a->SetNumberOfComponents(e.components == 2 ? 3 : 1);
    a->SetNumberOfTuples(n);
    for (vtkIdType i = 0; i < n; ++i) {
      const auto k = static_cast<std::size_t>(i);
      if (e.components == 2) {
        a->SetTuple3(i, e.values[2 * k], e.values[2 * k + 1], 0.0);
      } else {
        a->SetValue(i, e.values[k]);
      }
    }
    poly->GetPointData()->AddArray(a);
  }
  vtkNew<vtkDoubleArray> time;
  time->SetName("TimeValue");
  time->SetNumberOfValues(1);
  time->SetValue(0, s.header.time);
  poly->GetFieldData()->AddArray(time);

  vtkNew<vtkXMLPolyDataWriter> w;
  w->SetFileName(path.string().c_str());
  w->SetInputData(poly);
  w->SetDataModeToAppended();
  w->EncodeAppendedDataOff();
  w->SetCompressorTypeToZLib();
  w->SetHeaderTypeToUInt64();
  if (w->Write() != 1) throw InputError(path.string() + ": VTK could not write the file");
}

void write_collections(const fs::path& dir, const std::string& name, const std::vector<SeriesEntry>& entries) {
  std::ostringstream pvd, series;
  pvd.precision(std::numeric_limits<double>::max_digits10);
  series.precision(std::numeric_limits<double>::max_digits10);
  pvd << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt64\">\n  <Collection>\n";
  series << "{\n  \"file-series-version\" : \"1.0\",\n  \"files\" : [\n";
  for (std::size_t i = 0; i < entries.size(); ++i) {
    pvd << "    <DataSet timestep=\"" << entries[i].time << "\" group=\"\" part=\"0\" file=\"" << entries[i].file
        << "\"/>\n";
    series << "    { \"name\" : \"" << entries[i].file << "\", \"time\" : " << entries[i].time << " }"
           << (i + 1 < entries.size() ? "," : "") << "\n";
  }
  pvd << "  </Collection>\n</VTKFile>\n";
  series << "  ]\n}\n";
  for (const auto& [file, text] : {std::pair{dir / (name + ".pvd"), pvd.str()},
                                   std::pair{dir / (name + ".vtp.series"), series.str()}}) {
    std::ofstream f(file, std::ios::binary | std::ios::trunc);
    f << text;
    f.close();
    if (!f) throw InputError(file.string() + ": cannot write");
  }
}

}  // namespace mlpgr::postproc
