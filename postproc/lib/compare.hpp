#pragma once
/// `compare` (../shared/spec/interfaces.md §1.2): a time series against a reference series, the reference
/// linearly interpolated to the series' times.
#include <string>
#include <vector>

namespace mlpgr::postproc {

/// A numeric table: a CSV file with a header row (comma separated; column names from the header), or a
/// whitespace-separated table whose lines starting with '#' are comments (columns named "1", "2", ... by
/// position). Columns can always also be addressed by 1-based position.
struct Table {
  std::string path;
  std::vector<std::string> names;
  std::vector<std::vector<double>> columns;

  /// The column called `name`, or at 1-based position `name` when it is a number; InputError naming the
  /// file and the available columns otherwise.
  [[nodiscard]] const std::vector<double>& column(const std::string& name) const;
};

/// Reads a table; InputError (naming the file and line) when it is missing, empty or not numeric.
Table read_table(const std::string& path);

struct CompareResult {
  std::size_t points = 0;    ///< series rows inside the reference's time range (the only ones compared)
  double max_abs = 0.0;      ///< max |a - a_ref|
  double l2 = 0.0;           ///< sqrt(mean((a - a_ref)^2)) (seed paper's L2 error)
  double scale = 0.0;        ///< the reference scale: max |a_ref| over the compared times, or the given scale
  double relative_l2 = 0.0;  ///< l2 / scale
  double t_first = 0.0, t_last = 0.0;  ///< time range compared
};

/// Compares a(t) with a_ref(t_ref) (t_ref ascending; linear interpolation). Rows of a outside
/// [t_ref.front(), t_ref.back()] are skipped. `scale` > 0 replaces max |a_ref|. Throws InputError when
/// no row overlaps the reference or the reference times are not increasing.
CompareResult compare_series(const std::vector<double>& t, const std::vector<double>& a,
                             const std::vector<double>& t_ref, const std::vector<double>& a_ref, double scale);

}  // namespace mlpgr::postproc

namespace mlpgr::postproc {

/// a(t) = A exp(n t) + B exp(-n t) fitted to a series over [t_from, t_to] (validation.md,
/// rayleigh-taylor-linear): for each n the least-squares A, B; n minimises the residual.
struct GrowthFit {
  double rate = 0.0;  ///< n
  double a = 0.0;     ///< A
  double b = 0.0;     ///< B
  double rms = 0.0;   ///< sqrt(mean((a - fit)^2)) at the best n
  std::size_t points = 0;
};

/// Searches n in (0, max_rate] (a scan of 4000 values refined by golden sections to 1e-12 relative).
/// Throws InputError with fewer than 3 rows in the window or a non-positive max_rate.
GrowthFit fit_growth(const std::vector<double>& t, const std::vector<double>& a, double t_from, double t_to,
                     double max_rate = 50.0);

}  // namespace mlpgr::postproc
