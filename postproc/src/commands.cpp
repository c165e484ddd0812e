#include "commands.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>

#include "compare.hpp"
#include "mlpgr/errors.hpp"
#include "number_format.hpp"
#include "rundir.hpp"
#include "vtk_out.hpp"

namespace fs = std::filesystem;
using namespace mlpgr;
using namespace mlpgr::postproc;

namespace {

void add_vtk(CLI::App& app, std::function<void()>& action) {
  auto* sc = app.add_subcommand("vtk", "ParaView files: DIR/<case>_<step>.vtp for every snapshot (binary appended, zlib, "
                                       "64-bit headers), DIR/<case>.pvd and DIR/<case>.vtp.series");
  auto dir = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  sc->add_option("RUNDIR", *dir, "run directory")->required();
  sc->add_option("--out", *out, "output directory (created if missing)")->required();
  sc->callback([&action, dir, out] {
    action = [dir, out] {
      const RunDir run(*dir);
      // Check every snapshot before writing anything (a damaged run directory writes nothing).
      (void)run.times();
      std::error_code ec;
      fs::create_directories(*out, ec);
      if (!fs::is_directory(*out)) throw InputError(*out + ": cannot create the output directory");
      std::vector<SeriesEntry> entries;
      for (std::size_t i = 0; i < run.snapshot_files().size(); ++i) {
        const auto s = run.read(i);
        const std::string stem = run.snapshot_files()[i].path.stem().string();
        const std::string file = run.case_name() + "_" + stem + ".vtp";
        write_vtp(fs::path(*out) / file, s);
        entries.push_back({file, s.header.time});
      }
      write_collections(*out, run.case_name(), entries);
      std::cerr << "mlpgr-postproc: wrote " << entries.size() << " .vtp files, " << run.case_name() << ".pvd and "
                << run.case_name() << ".vtp.series to " << *out << "\n";
    };
  });
}

void add_compare(CLI::App& app, std::function<void()>& action) {
  auto* sc = app.add_subcommand("compare", "compare a CSV column with a reference interpolated in time: max abs error, "
                                           "L2 = sqrt(mean((a - a_ref)^2)), relative L2 = L2 / scale");
  struct Args {
    std::string file, reference, column, reference_column, time_column = "time", reference_time_column, out;
    double factor = 1.0, time_factor = 1.0, scale = 0.0;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  sc->add_option("FILE", a->file, "CSV file with a header row (e.g. the output of amplitude or metrics)")->required();
  sc->add_option("--reference", a->reference, "reference table: CSV with a header, or whitespace columns ('#' comments)")
      ->required();
  sc->add_option("--column", a->column, "column of FILE to compare")->required();
  sc->add_option("--reference-column", a->reference_column, "column of the reference (name or 1-based position; "
                                                            "default: the same name as --column)");
  sc->add_option("--time-column", a->time_column, "time column of FILE (default time)");
  sc->add_option("--reference-time-column", a->reference_time_column,
                 "time column of the reference (default: 'time' if it has one, else column 1)");
  sc->add_option("--reference-factor", a->factor, "multiply the reference values by this (e.g. a0 for a/a0 tables)");
  sc->add_option("--reference-time-factor", a->time_factor,
                 "multiply the reference times by this (e.g. 1/omega0 for tau = omega0 t tables)");
  sc->add_option("--scale", a->scale, "scale of the relative L2 (default: max |a_ref| over the compared times)");
  sc->add_flag("--json", a->json, "print a JSON object instead of CSV");
  sc->add_option("--out", a->out, "output file (default: stdout)");
  sc->callback([&action, a] {
    action = [a] {
      const Table series = read_table(a->file);
      const Table ref = read_table(a->reference);
      const auto& t = series.column(a->time_column);
      const auto& v = series.column(a->column);
      std::string rtc = a->reference_time_column;
      if (rtc.empty()) {
        rtc = "1";
        for (const auto& n : ref.names) {
          if (n == "time") rtc = "time";
        }
      }
      std::vector<double> tr = ref.column(rtc);
      std::vector<double> vr = ref.column(a->reference_column.empty() ? a->column : a->reference_column);
      for (auto& x : tr) x *= a->time_factor;
      for (auto& x : vr) x *= a->factor;
      if (a->scale < 0.0) throw InputError("--scale: expected a positive number");
      const CompareResult r = compare_series(t, v, tr, vr, a->scale);
      std::ostringstream os = number_stream();
      const std::string scale_kind = a->scale > 0.0 ? "given" : "max_abs_reference";
      if (a->json) {
        os << "{\"points\": " << r.points << ", \"t_first\": " << r.t_first << ", \"t_last\": " << r.t_last
           << ", \"max_abs_error\": " << r.max_abs << ", \"l2_error\": " << r.l2 << ", \"scale\": " << r.scale
           << ", \"scale_kind\": \"" << scale_kind << "\", \"relative_l2_error\": " << r.relative_l2 << "}\n";
      } else {
        os << "points,t_first,t_last,max_abs_error,l2_error,scale,relative_l2_error\n"
           << r.points << ',' << r.t_first << ',' << r.t_last << ',' << r.max_abs << ',' << r.l2 << ',' << r.scale
           << ',' << r.relative_l2 << '\n';
      }
      if (a->out.empty()) {
        std::cout << os.str();
      } else {
        std::ofstream f(a->out, std::ios::trunc);
        f << os.str();
        f.close();
        if (!f) throw InputError(a->out + ": cannot write");
      }
    };
  });
}

}  // namespace

void add_file_commands(CLI::App& app, std::function<void()>& action) {
  add_vtk(app, action);
  add_compare(app, action);
}
