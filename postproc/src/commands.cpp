#include "commands.hpp"

#include <cmath>
#include <cstdlib>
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

void add_growth(CLI::App& app, std::function<void()>& action) {
  auto* sc = app.add_subcommand("growth", "fit a(t) = A exp(n t) + B exp(-n t) to a CSV column over a time window "
                                          "(e.g. the amplitude of rayleigh-taylor-linear): n, A, B, rms residual");
  struct Args {
    std::string file, column = "amplitude", time_column = "time";
    double from = 0.0, to = 0.0, max_rate = 50.0;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  sc->add_option("FILE", a->file, "CSV file with a header row (e.g. the output of amplitude)")->required();
  sc->add_option("--column", a->column, "column to fit (default amplitude)");
  sc->add_option("--time-column", a->time_column, "time column (default time)");
  sc->add_option("--from", a->from, "start of the fitted window")->required();
  sc->add_option("--to", a->to, "end of the fitted window")->required();
  sc->add_option("--max-rate", a->max_rate, "largest n searched (default 50)");
  sc->add_flag("--json", a->json, "print a JSON object instead of CSV");
  sc->callback([&action, a] {
    action = [a] {
      const Table series = read_table(a->file);
      const GrowthFit f = fit_growth(series.column(a->time_column), series.column(a->column), a->from, a->to,
                                     a->max_rate);
      std::ostringstream os = number_stream();
      if (a->json) {
        os << "{\"points\": " << f.points << ", \"rate\": " << f.rate << ", \"A\": " << f.a << ", \"B\": " << f.b
           << ", \"rms_residual\": " << f.rms << "}\n";
      } else {
        os << "points,rate,A,B,rms_residual\n" << f.points << ',' << f.rate << ',' << f.a << ',' << f.b << ',' << f.rms
           << '\n';
      }
      std::cout << os.str();
    };
  });
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (const char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

void add_plot(CLI::App& app, std::function<void()>& action) {
  auto* sc = app.add_subcommand("plot", "PNG figures (matplotlib, postproc/plot.py run with /usr/bin/python3) of the "
                                        "CSVs of the other subcommands, with reference curves: bubble, "
                                        "capillary-wave, droplet, rayleigh-taylor");
  struct Args {
    std::string kind, metrics, amplitude, profile, extremes, reference, run, out;
    std::vector<double> times;
    double jump = std::numeric_limits<double>::quiet_NaN();
  };
  auto a = std::make_shared<Args>();
  sc->add_option("KIND", a->kind, "bubble | capillary-wave | droplet | rayleigh-taylor")
      ->required()
      ->check(CLI::IsMember({"bubble", "capillary-wave", "droplet", "rayleigh-taylor"}));
  sc->add_option("--metrics", a->metrics, "metrics CSV (bubble: required; droplet: max-speed history)");
  sc->add_option("--amplitude", a->amplitude, "amplitude CSV (capillary-wave)");
  sc->add_option("--profile", a->profile, "pressure profile CSV (droplet)");
  sc->add_option("--extremes", a->extremes, "extremes CSV (rayleigh-taylor)");
  sc->add_option("--reference", a->reference, "bubble: Hysing time-series file; capillary-wave: CSV of `reference "
                                              "capillary-wave`");
  sc->add_option("--jump", a->jump, "droplet: Laplace jump sigma / R drawn above the outside plateau");
  sc->add_option("--run", a->run, "rayleigh-taylor: run directory for the particle plots");
  sc->add_option("--times", a->times, "rayleigh-taylor: times of the particle plots (nearest snapshots)")->delimiter(',');
  sc->add_option("--out", a->out, "output directory for the PNG files")->required();
  sc->callback([&action, a] {
    action = [a] {
      auto need = [](const std::string& opt, const std::string& file) {
        if (file.empty()) throw InputError(opt + ": required for this kind of plot");
        if (!fs::is_regular_file(file)) throw InputError(opt + " " + file + ": no such file");
      };
      auto maybe = [&need](const std::string& opt, const std::string& file) {
        if (!file.empty()) need(opt, file);
      };
      const char* env = std::getenv("MLPGR_PLOT_SCRIPT");
      const std::string script = env != nullptr ? env : MLPGR_PLOT_SCRIPT_DEFAULT;
      if (!fs::is_regular_file(script)) throw InputError(script + ": plot script not found (set MLPGR_PLOT_SCRIPT)");
      std::string cmd = "/usr/bin/python3 " + quote(script) + " " + a->kind;
      std::vector<fs::path> temporaries;
      if (a->kind == "bubble") {
        need("--metrics", a->metrics);
        maybe("--reference", a->reference);
        cmd += " --metrics " + quote(a->metrics);
        if (!a->reference.empty()) cmd += " --reference " + quote(a->reference);
      } else if (a->kind == "capillary-wave") {
        need("--amplitude", a->amplitude);
        maybe("--reference", a->reference);
        cmd += " --amplitude " + quote(a->amplitude);
        if (!a->reference.empty()) cmd += " --reference " + quote(a->reference);
      } else if (a->kind == "droplet") {
        need("--profile", a->profile);
        maybe("--metrics", a->metrics);
        cmd += " --profile " + quote(a->profile);
        if (std::isfinite(a->jump)) cmd += " --jump " + std::to_string(a->jump);
        if (!a->metrics.empty()) cmd += " --metrics " + quote(a->metrics);
      } else {
        need("--extremes", a->extremes);
        cmd += " --extremes " + quote(a->extremes);
        if (!a->times.empty()) {
          if (a->run.empty()) throw InputError("--times: needs --run RUNDIR");
          const RunDir run(a->run);
          std::vector<std::size_t> which;
          for (const double t : a->times) which.push_back(run.nearest(t));
          fs::create_directories(a->out);
          cmd += " --particles";
          for (std::size_t k = 0; k < which.size(); ++k) {
            const auto s = run.read(which[k]);
            const fs::path tmp = fs::path(a->out) / (".particles_" + std::to_string(k) + ".csv");
            std::ofstream f(tmp);
            f << "x,y,phase\n";
            f.precision(10);
            for (std::size_t i = 0; i < s.size(); ++i) {
              if (s.kind[i] == Kind::fluid) f << s.position[i].x() << ',' << s.position[i].y() << ',' << int(s.phase[i]) << '\n';
            }
            temporaries.push_back(tmp);
            std::ostringstream spec = number_stream();
            spec << s.header.time << '=' << tmp.string();
            cmd += " " + quote(spec.str());
          }
        }
      }
      cmd += " --out " + quote(a->out);
      const int status = std::system(cmd.c_str());
      for (const auto& t : temporaries) fs::remove(t);
      if (status != 0) throw InputError("plot: " + cmd + " failed (status " + std::to_string(status) + ")");
    };
  });
}

}  // namespace

void add_file_commands(CLI::App& app, std::function<void()>& action) {
  add_vtk(app, action);
  add_compare(app, action);
  add_growth(app, action);
  add_plot(app, action);
}
