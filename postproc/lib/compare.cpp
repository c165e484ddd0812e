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

namespace mlpgr::postproc {

namespace {

/// Least-squares A', B' of A' e^{n s} + B' e^{-n s} (s = t - t_mid) and the residual sum of squares.
double growth_residual(const std::vector<double>& s, const std::vector<double>& a, double n, double& ca, double& cb) {
  double m11 = 0, m12 = 0, m22 = 0, r1 = 0, r2 = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double e = std::exp(n * s[i]), f = 1.0 / e;
    m11 += e * e;
    m12 += e * f;
    m22 += f * f;
    r1 += e * a[i];
    r2 += f * a[i];
  }
  const double det = m11 * m22 - m12 * m12;
  if (!(std::abs(det) > 1e-14 * m11 * m22)) {
    ca = cb = 0.0;
    return std::numeric_limits<double>::infinity();
  }
  ca = (m22 * r1 - m12 * r2) / det;
  cb = (m11 * r2 - m12 * r1) / det;
  double sum = 0.0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double d = a[i] - ca * std::exp(n * s[i]) - cb * std::exp(-n * s[i]);
    sum += d * d;
  }
  return sum;
}

}  // namespace

GrowthFit fit_growth(const std::vector<double>& t, const std::vector<double>& a, double t_from, double t_to,
                     double max_rate) {
  if (t.size() != a.size()) throw InputError("growth: inconsistent columns");
  if (!(max_rate > 0.0)) throw InputError("growth: the largest rate searched must be > 0");
  std::vector<double> tt, aa;
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (t[i] >= t_from && t[i] <= t_to && std::isfinite(a[i])) {
      tt.push_back(t[i]);
      aa.push_back(a[i]);
    }
  }
  if (tt.size() < 3) {
    throw InputError("growth: fewer than 3 rows between t = " + std::to_string(t_from) + " and " + std::to_string(t_to));
  }
  const double mid = 0.5 * (tt.front() + tt.back());
  for (auto& x : tt) x -= mid;
  double ca = 0, cb = 0;
  constexpr int scan = 4000;
  double best_n = max_rate / scan, best = std::numeric_limits<double>::infinity();
  for (int k = 1; k <= scan; ++k) {
    const double n = max_rate * k / scan;
    const double r = growth_residual(tt, aa, n, ca, cb);
    if (r < best) {
      best = r;
      best_n = n;
    }
  }
  // Golden sections on the bracket around the best scanned value.
  double lo = std::max(best_n - max_rate / scan, 1e-12 * max_rate), hi = best_n + max_rate / scan;
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
  double f1 = growth_residual(tt, aa, x1, ca, cb), f2 = growth_residual(tt, aa, x2, ca, cb);
  while (hi - lo > 1e-12 * hi) {
    if (f1 < f2) {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - g * (hi - lo);
      f1 = growth_residual(tt, aa, x1, ca, cb);
    } else {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + g * (hi - lo);
      f2 = growth_residual(tt, aa, x2, ca, cb);
    }
  }
  GrowthFit fit;
  fit.rate = 0.5 * (lo + hi);
  const double res = growth_residual(tt, aa, fit.rate, ca, cb);
  fit.a = ca * std::exp(-fit.rate * mid);
  fit.b = cb * std::exp(fit.rate * mid);
  fit.rms = std::sqrt(res / static_cast<double>(tt.size()));
  fit.points = tt.size();
  return fit;
}

}  // namespace mlpgr::postproc
