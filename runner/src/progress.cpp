// Case summary (dimensionless numbers) and the progress line.
#include "progress.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <variant>

namespace mlpgr::runner {

namespace {

std::string g4(double v) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

struct LengthScale {
  double value = 0;
  std::string what;
};

LengthScale length_scale(const CaseSpec& spec) {
  for (auto it = spec.fill.rbegin(); it != spec.fill.rend(); ++it) {
    if (const auto* c = std::get_if<CircleRegion>(&it->region)) {
      return {2.0 * c->radius,
              "diameter of the circle of fill entry " + std::to_string(spec.fill.rend() - it - 1)};
    }
    if (const auto* e = std::get_if<EllipseRegion>(&it->region)) {
      return {2.0 * std::max(e->semi_axes.x(), e->semi_axes.y()),
              "major axis of the ellipse of fill entry " + std::to_string(spec.fill.rend() - it - 1)};
    }
  }
  const Vec2 l = spec.domain.length();
  return {std::min(l.x(), l.y()), "smaller side of the domain"};
}

}  // namespace

std::vector<std::string> case_summary(const CaseSpec& spec, const ParticleSet& particles) {
  std::vector<std::string> out;
  std::vector<std::int64_t> per_fluid(spec.fluids.size(), 0);
  std::int64_t walls = 0, dummies = 0;
  for (std::size_t i = 0; i < particles.size(); ++i) {
    switch (particles.kind[i]) {
      case Kind::fluid:
        if (particles.phase[i] < per_fluid.size()) ++per_fluid[particles.phase[i]];
        break;
      case Kind::wall:
        ++walls;
        break;
      case Kind::dummy:
        ++dummies;
        break;
    }
  }
  std::string counts = "particles: " + std::to_string(particles.size()) + " (";
  for (std::size_t f = 0; f < spec.fluids.size(); ++f) {
    counts += std::to_string(per_fluid[f]) + " " + spec.fluids[f].name + ", ";
  }
  counts += std::to_string(walls) + " wall, " + std::to_string(dummies) +
            " dummy); spacing dx = " + g4(spec.spacing);
  out.push_back(counts);

  const LengthScale L = length_scale(spec);
  const double g = spec.gravity.norm();
  double u_fill = 0.0;
  for (const FillEntry& e : spec.fill) {
    double u = e.velocity.norm();
    if (e.taylor_green) u += std::abs(e.taylor_green->amplitude);
    u_fill = std::max(u_fill, u);
  }
  double U = 0.0;
  std::string u_what;
  if (u_fill > 0.0) {
    U = u_fill;
    u_what = "largest initial fill speed";
  } else if (g > 0.0) {
    U = std::sqrt(g * L.value);
    u_what = "sqrt(|g| L)";
  }
  out.push_back("scales: L = " + g4(L.value) + " (" + L.what + ")" +
                (U > 0.0 ? ", U = " + g4(U) + " (" + u_what + ")" : std::string(", no velocity scale")));

  if (U > 0.0) {
    std::string re;
    for (const Fluid& f : spec.fluids) {
      if (f.viscosity <= 0.0) continue;
      re += (re.empty() ? "" : ", ") + std::string("Re(") + f.name +
            ") = " + g4(f.density * U * L.value / f.viscosity);
    }
    if (!re.empty()) out.push_back("Reynolds rho U L / mu: " + re);
  }
  const double sigma = spec.surface_tension;
  if (sigma > 0.0) {
    std::string oh;
    for (const Fluid& f : spec.fluids) {
      oh += (oh.empty() ? "" : ", ") + std::string("Oh(") + f.name +
            ") = " + g4(f.viscosity / std::sqrt(f.density * sigma * L.value));
    }
    out.push_back("Ohnesorge mu / sqrt(rho sigma L): " + oh);
  }
  if (spec.fluids.size() == 2) {
    const int first = spec.fill.empty() ? 0 : spec.fill.front().fluid;
    const Fluid& a = spec.fluids[static_cast<std::size_t>(first)];
    const Fluid& b = spec.fluids[static_cast<std::size_t>(1 - first)];
    if (sigma > 0.0 && g > 0.0) {
      out.push_back(
          "Eotvos rho_" + a.name + " g L^2 / sigma = " + g4(a.density * g * L.value * L.value / sigma) +
          ", Bond |rho_" + a.name + " - rho_" + b.name +
          "| g L^2 / sigma = " + g4(std::abs(a.density - b.density) * g * L.value * L.value / sigma));
    }
    std::string ratios = "ratios " + a.name + "/" + b.name + ": density " + g4(a.density / b.density);
    if (b.viscosity > 0.0) ratios += ", viscosity " + g4(a.viscosity / b.viscosity);
    if (g > 0.0) {
      ratios += "; Atwood |rho_1 - rho_2| / (rho_1 + rho_2) = " +
                g4(std::abs(a.density - b.density) / (a.density + b.density));
    }
    out.push_back(ratios);
  }
  return out;
}

Progress::Progress(Log& log, bool terminal, double t_end, double log_interval, double window)
    : log_(log), terminal_(terminal), t_end_(t_end), log_interval_(log_interval), window_(window) {
  last_log_ = last_live_ = Clock::now();
}

double Progress::steps_per_second() const {
  if (samples_.size() < 2) return 0.0;
  const double w = std::chrono::duration<double>(samples_.back().wall - samples_.front().wall).count();
  return w > 0.0 ? static_cast<double>(samples_.back().step - samples_.front().step) / w : 0.0;
}

double Progress::eta_seconds(double t) const {
  if (samples_.size() < 2) return -1.0;
  const double w = std::chrono::duration<double>(samples_.back().wall - samples_.front().wall).count();
  const double sim = samples_.back().t - samples_.front().t;
  if (w <= 0.0 || sim <= 0.0) return -1.0;
  return std::max(0.0, t_end_ - t) * w / sim;
}

std::string Progress::line(double t, std::int64_t step, double dt, std::string_view limit) const {
  char buf[320];
  const double pct = t_end_ > 0.0 ? 100.0 * t / t_end_ : 0.0;
  const std::string by = limit.empty() ? std::string() : " (" + std::string(limit) + ")";
  std::snprintf(buf, sizeof buf, "t = %.6g / %.6g (%.1f %%)  step %lld  dt %.3g%s  %.3g steps/s  ETA %s", t,
                t_end_, pct, static_cast<long long>(step), dt, by.c_str(), steps_per_second(),
                format_duration(eta_seconds(t)).c_str());
  return buf;
}

bool Progress::update(double t, std::int64_t step, double dt, std::string_view limit) {
  const auto now = Clock::now();
  samples_.push_back({now, t, step});
  while (samples_.size() > 2 && std::chrono::duration<double>(now - samples_[1].wall).count() > window_) {
    samples_.pop_front();
  }
  if (terminal_ && std::chrono::duration<double>(now - last_live_).count() >= 0.2) {
    log_.live(line(t, step, dt, limit));
    last_live_ = now;
  }
  if (std::chrono::duration<double>(now - last_log_).count() < log_interval_) return false;
  last_log_ = now;
  if (terminal_) {
    log_.file_only(line(t, step, dt, limit));
  } else {
    log_.info(line(t, step, dt, limit));
  }
  return true;
}

}  // namespace mlpgr::runner
