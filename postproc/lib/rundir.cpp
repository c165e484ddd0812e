#include "rundir.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "mlpgr/errors.hpp"

namespace mlpgr::postproc {

namespace fs = std::filesystem;

RunDir::RunDir(fs::path dir) : dir_(std::move(dir)) {
  std::error_code ec;
  if (!fs::is_directory(dir_, ec)) {
    throw InputError(dir_.string() + ": not a run directory (expected a directory holding case.json and snapshots/)");
  }
  const fs::path case_file = dir_ / "case.json";
  std::ifstream in(case_file);
  if (!in) throw InputError(case_file.string() + ": missing (expected the resolved case manifest of the run)");
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(case_file.string() + ": not valid JSON: " + e.what());
  }
  if (!doc.is_object()) throw InputError(case_file.string() + ": expected a JSON object");
  if (!doc.contains("name") || !doc["name"].is_string()) {
    throw InputError(case_file.string() + ": /name: expected a string");
  }
  name_ = doc["name"].get<std::string>();
  if (!doc.contains("fluids") || !doc["fluids"].is_object() || doc["fluids"].empty()) {
    throw InputError(case_file.string() + ": /fluids: expected a non-empty object of fluids");
  }
  for (const auto& [key, value] : doc["fluids"].items()) fluids_.push_back(key);
  std::sort(fluids_.begin(), fluids_.end());
  const auto* particles = doc.contains("particles") ? &doc["particles"] : nullptr;
  if (particles == nullptr || !particles->is_object() || !particles->contains("spacing") ||
      !(*particles)["spacing"].is_number() || !((*particles)["spacing"].get<double>() > 0.0)) {
    throw InputError(case_file.string() + ": /particles/spacing: expected a positive number");
  }
  spacing_ = (*particles)["spacing"].get<double>();
  if (doc.contains("domain") && doc["domain"].is_object()) {
    const auto& d = doc["domain"];
    if (d.contains("min") && d["min"].is_array() && !d["min"].empty() && d["min"][0].is_number()) {
      domain_min_x_ = d["min"][0].get<double>();
    }
    const bool periodic = d.contains("boundaries") && d["boundaries"].is_object() &&
                          d["boundaries"].value("left", std::string()) == "periodic" &&
                          d["boundaries"].value("right", std::string()) == "periodic";
    if (periodic && d.contains("max") && d["max"].is_array() && !d["max"].empty() && d["max"][0].is_number()) {
      period_x_ = d["max"][0].get<double>() - domain_min_x_;
    }
  }
  files_ = store::list_snapshots(dir_ / store::snapshots_dir);
  if (files_.empty()) {
    throw InputError((dir_ / store::snapshots_dir).string() + ": no snapshot (expected files <step>.h5)");
  }
}

std::uint8_t RunDir::phase_of(const std::string& name) const {
  const auto it = std::find(fluids_.begin(), fluids_.end(), name);
  if (it == fluids_.end()) {
    std::string known;
    for (const auto& f : fluids_) known += (known.empty() ? "" : ", ") + f;
    throw InputError("unknown fluid '" + name + "' (the fluids of case " + name_ + " are: " + known + ")");
  }
  return static_cast<std::uint8_t>(it - fluids_.begin());
}

store::Snapshot RunDir::read(std::size_t i) const { return store::read_snapshot(files_.at(i).path); }

const std::vector<double>& RunDir::times() const {
  if (times_.empty()) {
    for (std::size_t i = 0; i < files_.size(); ++i) times_.push_back(read(i).header.time);
  }
  return times_;
}

std::size_t RunDir::nearest(double t) const {
  const auto& ts = times();
  if (!std::isfinite(t)) throw InputError("--time: expected a finite number");
  const double first = ts.front();
  const double last = ts.back();
  const double tol = ts.size() > 1 ? 0.5 * (last - first) / static_cast<double>(ts.size() - 1)
                                   : 1e-9 * std::max(1.0, std::abs(first));
  if (t < first - tol || t > last + tol) {
    std::ostringstream os;
    os.precision(10);
    os << "time " << t << " is outside the run " << dir_.string() << " (its snapshots cover t = " << first
       << " ... " << last << ")";
    throw InputError(os.str());
  }
  std::size_t best = 0;
  for (std::size_t i = 1; i < ts.size(); ++i) {
    if (std::abs(ts[i] - t) < std::abs(ts[best] - t)) best = i;
  }
  return best;
}

}  // namespace mlpgr::postproc
