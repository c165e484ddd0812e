// mlpgr-postproc: reads run directories (../shared/spec/interfaces.md §1.2). Only main() maps exceptions to
// exit codes (§2). Every subcommand computes its whole output first and writes it at the end, so a bad
// input (exit 2) leaves nothing written or overwritten.
#include <CLI/CLI.hpp>
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "analysis.hpp"
#include "commands.hpp"
#include "mlpgr/errors.hpp"
#include "mlpgr/version.hpp"
#include "number_format.hpp"
#include "reference.hpp"
#include "rundir.hpp"

namespace {

using namespace mlpgr;
using namespace mlpgr::postproc;

/// Writes `text` to `out` (or stdout when empty); InputError when the file cannot be written.
void emit(const std::string& out, const std::string& text) {
  if (out.empty()) {
    std::cout << text;
    return;
  }
  std::ofstream f(out, std::ios::binary | std::ios::trunc);
  if (!f) throw InputError(out + ": cannot open for writing");
  f << text;
  f.close();
  if (!f) throw InputError(out + ": write failed");
}

std::ostringstream csv() { return number_stream(); }

Vec2 parse_point(const std::string& option, const std::string& text) {
  std::istringstream is(text);
  double x = 0.0, y = 0.0;
  char comma = 0;
  if (!(is >> x >> comma >> y) || comma != ',' || !(is >> std::ws).eof() || !std::isfinite(x) || !std::isfinite(y)) {
    throw InputError(option + ": expected X,Y (two numbers separated by a comma), got '" + text + "'");
  }
  return {x, y};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"mlpgr-postproc: reads run directories: metrics, profiles, interface data, VTK files, reference solutions, plots", "mlpgr-postproc"};
  app.set_version_flag("--version", std::string("mlpgr-postproc ") + mlpgr::version + " (git " + mlpgr::git_commit + ")");
  app.require_subcommand(0, 1);
  std::function<void()> action;

  // ---- reference ----
  auto* ref = app.add_subcommand("reference", "exact reference solutions: capillary-wave, laplace");
  ref->require_subcommand(1);
  {
    auto* cw = ref->add_subcommand("capillary-wave",
                                   "Prosperetti's initial-value solution of a planar capillary wave (equal kinematic "
                                   "viscosities, no gravity, released from rest); CSV time,amplitude");
    auto p = std::make_shared<CapillaryWaveParameters>();
    auto t_end = std::make_shared<double>(0.0);
    auto dt = std::make_shared<double>(0.0);
    auto out = std::make_shared<std::string>();
    cw->add_option("--density-l", p->density_l, "density of one fluid")->required();
    cw->add_option("--density-k", p->density_k, "density of the other fluid (0: free surface)")->required();
    cw->add_option("--kinematic-viscosity", p->kinematic_viscosity, "kinematic viscosity of both fluids")->required();
    cw->add_option("--surface-tension", p->surface_tension, "surface tension coefficient sigma")->required();
    cw->add_option("--wavelength", p->wavelength, "wavelength lambda")->required();
    cw->add_option("--amplitude", p->amplitude, "initial amplitude a0")->required();
    cw->add_option("--t-end", *t_end, "last time (> 0)")->required();
    cw->add_option("--dt", *dt, "output interval (default t-end / 1000)");
    cw->add_option("--out", *out, "CSV file (default: stdout)");
    cw->callback([&action, p, t_end, dt, out] {
      action = [p, t_end, dt, out] {
        if (!(std::isfinite(*t_end) && *t_end > 0.0)) throw InputError("--t-end: expected a positive number");
        const double step = *dt > 0.0 ? *dt : *t_end / 1000.0;
        if (!std::isfinite(step) || *dt < 0.0) throw InputError("--dt: expected a positive number");
        const auto n = static_cast<std::size_t>(std::floor(*t_end / step * (1.0 + 1e-12)));
        if (n > 10'000'000) throw InputError("--dt: more than 10^7 rows; expected a larger --dt");
        std::vector<double> times(n + 1);
        for (std::size_t i = 0; i <= n; ++i) times[i] = static_cast<double>(i) * step;
        const auto a = prosperetti_amplitude(*p, times);
        auto os = csv();
        os << "time,amplitude\n";
        for (std::size_t i = 0; i <= n; ++i) os << times[i] << ',' << a[i] << '\n';
        emit(*out, os.str());
      };
    });
  }
  {
    auto* lp = ref->add_subcommand("laplace", "Laplace pressure jump sigma / R of a circular interface in 2-D; CSV "
                                              "radius,surface_tension,pressure_jump");
    auto r = std::make_shared<double>(0.0);
    auto sigma = std::make_shared<double>(0.0);
    auto out = std::make_shared<std::string>();
    lp->add_option("--radius", *r, "radius R (> 0)")->required();
    lp->add_option("--surface-tension", *sigma, "surface tension coefficient sigma (>= 0)")->required();
    lp->add_option("--out", *out, "CSV file (default: stdout)");
    lp->callback([&action, r, sigma, out] {
      action = [r, sigma, out] {
        const double jump = laplace_jump(*r, *sigma);
        auto os = csv();
        os << "radius,surface_tension,pressure_jump\n" << *r << ',' << *sigma << ',' << jump << '\n';
        emit(*out, os.str());
      };
    });
  }

  // ---- metrics ----
  {
    auto* sc = app.add_subcommand("metrics", "per snapshot: area, centroid, mean velocity and circularity of one fluid, "
                                             "max particle speed; CSV time,area,centroid_x,centroid_y,velocity_x,"
                                             "velocity_y,circularity,max_speed,from_interface (1: the region inside closed interface curves, "
                                             "0: particle volumes; docs/postproc.md)");
    auto dir = std::make_shared<std::string>();
    auto fluid = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    sc->add_option("RUNDIR", *dir, "run directory")->required();
    sc->add_option("--fluid", *fluid, "fluid name (a key of \"fluids\" in case.json)")->required();
    sc->add_option("--out", *out, "CSV file (default: stdout)");
    sc->callback([&action, dir, fluid, out] {
      action = [dir, fluid, out] {
        const RunDir run(*dir);
        const auto phase = run.phase_of(*fluid);
        auto os = csv();
        os << "time,area,centroid_x,centroid_y,velocity_x,velocity_y,circularity,max_speed,from_interface\n";
        for (std::size_t i = 0; i < run.snapshot_files().size(); ++i) {
          const auto s = run.read(i);
          const auto m = fluid_metrics(s, phase, run.spacing());
          os << s.header.time << ',' << m.area << ',' << m.centroid.x() << ',' << m.centroid.y() << ','
             << m.velocity.x() << ',' << m.velocity.y() << ',' << m.circularity << ',' << m.max_speed << ','
             << (m.from_interface ? 1 : 0) << '\n';
        }
        emit(*out, os.str());
      };
    });
  }

  // ---- amplitude ----
  {
    auto* sc = app.add_subcommand("amplitude", "per snapshot: interface elevation at abscissa X (weighted quadratic "
                                               "fit through the interface particles) and amplitude = elevation - "
                                               "initial mean level; CSV time,elevation,amplitude");
    auto dir = std::make_shared<std::string>();
    auto x = std::make_shared<double>(0.0);
    auto fluid = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    sc->add_option("RUNDIR", *dir, "run directory")->required();
    sc->add_option("--x", *x, "abscissa X")->required();
    sc->add_option("--fluid", *fluid, "use only this fluid's interface particles (default: all)");
    sc->add_option("--out", *out, "CSV file (default: stdout)");
    sc->callback([&action, dir, x, fluid, out] {
      action = [dir, x, fluid, out] {
        const RunDir run(*dir);
        const int phase = fluid->empty() ? -1 : run.phase_of(*fluid);
        auto os = csv();
        os << "time,elevation,amplitude\n";
        double mean = 0.0;
        for (std::size_t i = 0; i < run.snapshot_files().size(); ++i) {
          const auto s = run.read(i);
          const auto pts = interface_points(s, phase);
          if (pts.empty()) {
            throw InputError(run.snapshot_files()[i].path.string() + ": no interface particle" +
                             (fluid->empty() ? std::string() : " of fluid " + *fluid));
          }
          if (i == 0) {
            for (const auto& p : pts) mean += p.y();
            mean /= static_cast<double>(pts.size());
          }
          const double e = interface_elevation(pts, *x, run.spacing(), run.period_x());
          os << s.header.time << ',' << e << ',' << e - mean << '\n';
        }
        emit(*out, os.str());
      };
    });
  }

  // ---- interface ----
  {
    auto* sc = app.add_subcommand("interface", "one row per interface particle: position, fitted curvature and "
                                               "normal (all snapshots, or the one nearest --time); CSV time,x,y,"
                                               "curvature,normal_x,normal_y");
    auto dir = std::make_shared<std::string>();
    auto t = std::make_shared<double>(0.0);
    auto out = std::make_shared<std::string>();
    sc->add_option("RUNDIR", *dir, "run directory")->required();
    auto* topt = sc->add_option("--time", *t, "only the snapshot nearest to this time");
    sc->add_option("--out", *out, "CSV file (default: stdout)");
    sc->callback([&action, dir, t, topt, out] {
      const bool one = topt->count() > 0;
      action = [dir, t, one, out] {
        const RunDir run(*dir);
        std::vector<std::size_t> which;
        if (one) {
          which.push_back(run.nearest(*t));
        } else {
          for (std::size_t i = 0; i < run.snapshot_files().size(); ++i) which.push_back(i);
        }
        auto os = csv();
        os << "time,x,y,curvature,normal_x,normal_y\n";
        for (const auto i : which) {
          const auto s = run.read(i);
          for (const auto& r : interface_rows(s, run.spacing(), run.period_x())) {
            os << s.header.time << ',' << r.position.x() << ',' << r.position.y() << ',' << r.curvature << ','
               << r.normal.x() << ',' << r.normal.y() << '\n';
          }
        }
        emit(*out, os.str());
      };
    });
  }

  // ---- extremes ----
  {
    auto* sc = app.add_subcommand("extremes", "per snapshot: lowest and highest interface particle (spike and bubble "
                                              "tips of Rayleigh-Taylor); CSV time,y_min,y_max");
    auto dir = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    sc->add_option("RUNDIR", *dir, "run directory")->required();
    sc->add_option("--out", *out, "CSV file (default: stdout)");
    sc->callback([&action, dir, out] {
      action = [dir, out] {
        const RunDir run(*dir);
        auto os = csv();
        os << "time,y_min,y_max\n";
        for (std::size_t i = 0; i < run.snapshot_files().size(); ++i) {
          const auto s = run.read(i);
          const auto [lo, hi] = interface_extremes(s);
          os << s.header.time << ',' << lo << ',' << hi << '\n';
        }
        emit(*out, os.str());
      };
    });
  }

  // ---- profile ----
  {
    auto* sc = app.add_subcommand("profile", "a field sampled along a segment at the snapshot nearest --time, each "
                                             "sample from the phase occupying that point; CSV s,x,y,value");
    auto dir = std::make_shared<std::string>();
    auto t = std::make_shared<double>(0.0);
    auto from = std::make_shared<std::string>();
    auto to = std::make_shared<std::string>();
    auto samples = std::make_shared<int>(201);
    auto field = std::make_shared<std::string>("pressure");
    auto out = std::make_shared<std::string>();
    sc->add_option("RUNDIR", *dir, "run directory")->required();
    sc->add_option("--time", *t, "time (the nearest snapshot is used)")->required();
    sc->add_option("--from", *from, "start point X0,Y0")->required();
    sc->add_option("--to", *to, "end point X1,Y1")->required();
    sc->add_option("--samples", *samples, "number of samples, ends included (default 201)");
    sc->add_option("--field", *field, "pressure|speed|velocity_x|velocity_y (default pressure)");
    sc->add_option("--out", *out, "CSV file (default: stdout)");
    sc->callback([&action, dir, t, from, to, samples, field, out] {
      action = [dir, t, from, to, samples, field, out] {
        const Vec2 a = parse_point("--from", *from);
        const Vec2 b = parse_point("--to", *to);
        const ProfileField f = parse_profile_field(*field);
        if (*samples < 2) throw InputError("--samples: expected at least 2, got " + std::to_string(*samples));
        const RunDir run(*dir);
        const auto s = run.read(run.nearest(*t));
        auto os = csv();
        os << "s,x,y,value\n";
        for (const auto& p : sample_profile(s, a, b, *samples, f, run.spacing(), run.period_x())) {
          os << p.s << ',' << p.position.x() << ',' << p.position.y() << ',' << p.value << '\n';
        }
        emit(*out, os.str());
      };
    });
  }

  add_file_commands(app, action);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    if (!action) {
      std::cout << (app.get_subcommands().empty() ? app.help() : app.get_subcommands().front()->help());
      return 0;
    }
    action();
  } catch (const mlpgr::InputError& e) {
    std::cerr << "mlpgr-postproc: " << e.what() << "\n";
    return 2;
  } catch (const mlpgr::NumericalError& e) {
    std::cerr << "mlpgr-postproc: numerical failure: " << e.what() << "\n";
    return 3;
  } catch (const std::exception& e) {
    std::cerr << "mlpgr-postproc: internal error (a bug, please report it): " << e.what() << "\n";
    return 1;
  }
  return 0;
}
