#include "compare.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include "mlpgr/errors.hpp"

namespace mlpgr::postproc {

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

bool parse_double(const std::string& text, double& v) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  std::size_t used = 0;
  try {
    v = std::stod(t, &used);
  } catch (const std::exception&) {
    // "nan" and "inf" are accepted by stod; anything else is not a number.
    return false;
  }
  return used == t.size();
}

}  // namespace

const std::vector<double>& Table::column(const std::string& name) const {
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return columns[i];
  }
  double v = 0.0;
  if (parse_double(name, v) && v >= 1.0 && v <= static_cast<double>(columns.size()) && v == std::floor(v)) {
    return columns[static_cast<std::size_t>(v) - 1];
  }
  std::string known;
  for (const auto& n : names) known += (known.empty() ? "" : ", ") + n;
  throw InputError(path + ": no column '" + name + "' (expected one of: " + known + ", or a position 1.." +
                   std::to_string(columns.size()) + ")");
}

Table read_table(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open (expected a CSV file with a header row or a numeric table)");
  Table t;
  t.path = path;
  std::string line;
  std::size_t lineno = 0;
  bool csv = false, first = true;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string s = trim(line);
    if (s.empty() || s[0] == '#') continue;
    std::vector<std::string> cells;
    if (first) csv = s.find(',') != std::string::npos;
    if (csv) {
      std::stringstream ss(s);
      std::string cell;
      while (std::getline(ss, cell, ',')) cells.push_back(trim(cell));
    } else {
      std::istringstream ss(s);
      std::string cell;
      while (ss >> cell) cells.push_back(cell);
    }
    std::vector<double> row(cells.size());
    bool numeric = true;
    for (std::size_t i = 0; i < cells.size(); ++i) numeric = numeric && parse_double(cells[i], row[i]);
    if (first) {
      first = false;
      t.columns.resize(cells.size());
      if (!numeric) {
        t.names = cells;
        continue;
      }
      for (std::size_t i = 0; i < cells.size(); ++i) t.names.push_back(std::to_string(i + 1));
    }
    if (!numeric || row.size() != t.columns.size()) {
      throw InputError(path + ":" + std::to_string(lineno) + ": expected " + std::to_string(t.columns.size()) +
                       " numbers, got '" + s + "'");
    }
    for (std::size_t i = 0; i < row.size(); ++i) t.columns[i].push_back(row[i]);
  }
  if (t.columns.empty() || t.columns[0].empty()) throw InputError(path + ": no data rows");
  return t;
}

CompareResult compare_series(const std::vector<double>& t, const std::vector<double>& a,
                             const std::vector<double>& t_ref, const std::vector<double>& a_ref, double scale) {
  if (t.size() != a.size() || t_ref.size() != a_ref.size() || t_ref.empty()) {
    throw InputError("compare: inconsistent or empty columns");
  }
  for (std::size_t i = 1; i < t_ref.size(); ++i) {
    if (!(t_ref[i] > t_ref[i - 1])) {
      throw InputError("compare: the reference times must increase strictly (row " + std::to_string(i + 1) + ")");
    }
  }
  CompareResult r;
  double sum2 = 0.0, ref_max = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (!(t[i] >= t_ref.front() && t[i] <= t_ref.back())) continue;
    // Linear interpolation in the bracketing reference interval.
    const auto it = std::upper_bound(t_ref.begin(), t_ref.end(), t[i]);
    double ref = 0.0;
    if (it == t_ref.end()) {
      ref = a_ref.back();
    } else {
      const auto k = static_cast<std::size_t>(it - t_ref.begin());
      const double w = (t[i] - t_ref[k - 1]) / (t_ref[k] - t_ref[k - 1]);
      ref = (1.0 - w) * a_ref[k - 1] + w * a_ref[k];
    }
    const double e = a[i] - ref;
    if (r.points == 0) r.t_first = t[i];
    r.t_last = t[i];
    ++r.points;
    r.max_abs = std::max(r.max_abs, std::abs(e));
    sum2 += e * e;
    ref_max = std::max(ref_max, std::abs(ref));
  }
  if (r.points == 0) throw InputError("compare: no row of the series lies inside the reference's time range");
  r.l2 = std::sqrt(sum2 / static_cast<double>(r.points));
  r.scale = scale > 0.0 ? scale : ref_max;
  r.relative_l2 = r.scale > 0.0 ? r.l2 / r.scale : std::numeric_limits<double>::infinity();
  return r;
}

}  // namespace mlpgr::postproc
