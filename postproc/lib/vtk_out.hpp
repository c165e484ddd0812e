#pragma once
/// ParaView files of a run (../shared/spec/interfaces.md §1.2, `vtk`): one VTK XML PolyData file per
/// snapshot, written by vtkXMLPolyDataWriter (appended raw binary, zlib compression, 64-bit headers),
/// one vertex cell per particle, point arrays velocity (3 components, z = 0), pressure, phase, kind,
/// interface, curvature (the snapshot's `curvature` dataset, 0 when it has none), id, and every other extra
/// dataset of the snapshot under its own name; the time as the field-data array TimeValue. Plus a .pvd
/// collection and a .vtp.series file (ParaView's JSON file-series format) listing the files with their
/// times.
#include <filesystem>
#include <string>
#include <vector>

#include "store.hpp"

namespace mlpgr::postproc {

/// Writes `s` to `path`; throws InputError when VTK cannot write the file.
void write_vtp(const std::filesystem::path& path, const store::Snapshot& s);

struct SeriesEntry {
  std::string file;  ///< file name relative to the collection's directory
  double time = 0.0;
};

/// `<dir>/<name>.pvd` and `<dir>/<name>.vtp.series` listing `entries`.
void write_collections(const std::filesystem::path& dir, const std::string& name, const std::vector<SeriesEntry>& entries);

}  // namespace mlpgr::postproc
