#include "reference.hpp"

#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>
#include <complex>
#include <limits>
#include <numbers>
#include <sstream>
#include <string>
#include <utility>

#include "faddeeva.h"
#include "mlpgr/errors.hpp"

namespace mlpgr::postproc {

namespace {

using Complex = std::complex<double>;

[[noreturn]] void throw_input(const std::string& what, double value) {
  std::ostringstream os;
  os.precision(17);
  os << what << ", got " << value;
  throw InputError(os.str());
}

void check_parameters(const CapillaryWaveParameters& p) {
  const std::string where = "capillary-wave reference: ";
  if (!(p.density_l >= 0.0) || !std::isfinite(p.density_l))
    throw_input(where + "density_l must be >= 0", p.density_l);
  if (!(p.density_k >= 0.0) || !std::isfinite(p.density_k))
    throw_input(where + "density_k must be >= 0", p.density_k);
  if (!(p.density_l + p.density_k > 0.0))
    throw_input(where + "density_l + density_k must be > 0", p.density_l + p.density_k);
  if (!(p.kinematic_viscosity >= 0.0) || !std::isfinite(p.kinematic_viscosity))
    throw_input(where + "kinematic_viscosity must be >= 0", p.kinematic_viscosity);
  if (!(p.surface_tension > 0.0) || !std::isfinite(p.surface_tension))
    throw_input(where + "surface_tension must be > 0", p.surface_tension);
  if (!(p.wavelength > 0.0) || !std::isfinite(p.wavelength))
    throw_input(where + "wavelength must be > 0", p.wavelength);
  if (!std::isfinite(p.amplitude)) throw_input(where + "amplitude must be finite", p.amplitude);
}

/// Faddeeva function w(z) = exp(-z^2) erfc(-i z), from libcerf through faddeeva.c.
Complex faddeeva_w(Complex z) {
  double re = 0.0;
  double im = 0.0;
  mlpgr_faddeeva_w(z.real(), z.imag(), &re, &im);
  return {re, im};
}

/// Monic quartic z^4 + c[0] z^3 + c[1] z^2 + c[2] z + c[3] and its derivative at z (Horner).
std::pair<Complex, Complex> quartic_and_derivative(const std::array<double, 4>& c, Complex z) {
  Complex p = 1.0;
  Complex dp = 0.0;
  for (double ci : c) {
    dp = dp * z + p;
    p = p * z + ci;
  }
  return {p, dp};
}

/// The four roots of a monic real quartic: eigenvalues of its companion matrix (Eigen's real
/// EigenSolver: Hessenberg reduction and Francis double-shift QR), each then polished by Newton's
/// method on the polynomial itself to remove the eigensolver's backward error.
std::array<Complex, 4> quartic_roots(const std::array<double, 4>& c) {
  Eigen::Matrix4d companion = Eigen::Matrix4d::Zero();
  for (int j = 0; j < 4; ++j) companion(0, j) = -c[static_cast<std::size_t>(j)];
  for (int i = 1; i < 4; ++i) companion(i, i - 1) = 1.0;
  const Eigen::EigenSolver<Eigen::Matrix4d> solver(companion, /*computeEigenvectors=*/false);
  if (solver.info() != Eigen::Success)
    throw NumericalError(
        "capillary-wave reference: eigenvalues of the quartic's companion matrix did not converge");
  std::array<Complex, 4> roots{};
  for (int i = 0; i < 4; ++i) {
    Complex z = solver.eigenvalues()(i);
    double last_step = std::numeric_limits<double>::infinity();
    for (int iter = 0; iter < 8; ++iter) {
      const auto [p, dp] = quartic_and_derivative(c, z);
      if (dp == 0.0) break;
      const Complex step = p / dp;
      // Stop once Newton no longer contracts (round-off level reached).
      if (!(std::abs(step) < last_step)) break;
      z -= step;
      last_step = std::abs(step);
    }
    roots[static_cast<std::size_t>(i)] = z;
  }
  return roots;
}

/// exp((zeta^2 - eps) tau) erfc(zeta sqrt(tau)) without overflow. With xi = i zeta sqrt(tau),
/// exp(zeta^2 tau) erfc(zeta sqrt(tau)) = w(xi). For Re(zeta) >= 0 (Im xi >= 0) w is bounded, so the
/// term is exp(-eps tau) w(xi). For Re(zeta) < 0, w(xi) grows like 2 exp(-xi^2) and the product
/// exp(-eps tau) w(xi) would become 0 * inf for large tau; the reflection w(xi) = 2 exp(-xi^2) - w(-xi)
/// (Abramowitz & Stegun 7.1.11) splits it into 2 exp((zeta^2 - eps) tau), with the exponents combined,
/// minus exp(-eps tau) w(-xi), with w bounded again.
Complex scaled_erfc_term(Complex zeta, double eps, double tau, double sqrt_tau, double decay) {
  const Complex xi = Complex(0.0, 1.0) * zeta * sqrt_tau;
  if (zeta.real() >= 0.0) return decay * faddeeva_w(xi);
  return 2.0 * std::exp((zeta * zeta - eps) * tau) - decay * faddeeva_w(-xi);
}

}  // namespace

double laplace_jump(double radius, double sigma) {
  if (!(radius > 0.0) || !std::isfinite(radius)) throw_input("laplace reference: radius must be > 0", radius);
  if (!(sigma >= 0.0) || !std::isfinite(sigma))
    throw_input("laplace reference: surface_tension must be >= 0", sigma);
  return sigma / radius;
}

double capillary_wave_omega0(const CapillaryWaveParameters& p) {
  check_parameters(p);
  const double k = 2.0 * std::numbers::pi / p.wavelength;
  return std::sqrt(p.surface_tension * k * k * k / (p.density_l + p.density_k));
}

// Prosperetti (1981), in the form of ../shared/notes/prosperetti.md §2.2, written in the variables
// scaled by omega0: tau = omega0 t, zeta = z / sqrt(omega0), eps = nu k^2 / omega0. With u0 = 0, g = 0:
//   zeta^4 - 4 beta eps^1/2 zeta^3 + 2 (1 - 6 beta) eps zeta^2 + 4 (1 - 3 beta) eps^3/2 zeta
//          + (1 - 4 beta) eps^2 + 1 = 0,                          beta = rho_l rho_k / (rho_l + rho_k)^2,
//   a/a0 = 4 (1 - 4 beta) eps^2 / (8 (1 - 4 beta) eps^2 + 1) erfc(sqrt(eps tau))
//          + sum_i zeta_i / (Z_i (zeta_i^2 - eps)) exp((zeta_i^2 - eps) tau) erfc(zeta_i sqrt(tau)),
//   Z_i = prod_{j != i} (zeta_j - zeta_i).
// exp(zeta^2 tau) erfc(zeta sqrt(tau)) overflows / cancels for large tau, so it is evaluated through
// the Faddeeva function w(i zeta sqrt(tau)) (w(x) = exp(-x^2) erfc(-i x), libcerf), see scaled_erfc_term.
std::vector<double> prosperetti_amplitude(const CapillaryWaveParameters& p, std::span<const double> times) {
  check_parameters(p);
  for (double t : times)
    if (!(t >= 0.0) || !std::isfinite(t))
      throw_input("capillary-wave reference: times must be finite and >= 0", t);

  const double omega0 = capillary_wave_omega0(p);
  const double k = 2.0 * std::numbers::pi / p.wavelength;
  const double rho_sum = p.density_l + p.density_k;
  const double beta = p.density_l * p.density_k / (rho_sum * rho_sum);
  const double eps = p.kinematic_viscosity * k * k / omega0;
  const double s = std::sqrt(eps);

  const std::array<double, 4> c{-4.0 * beta * s, 2.0 * (1.0 - 6.0 * beta) * eps,
                                4.0 * (1.0 - 3.0 * beta) * eps * s, (1.0 - 4.0 * beta) * eps * eps + 1.0};
  const std::array<Complex, 4> zeta = quartic_roots(c);

  // Partial-fraction weights. Near a repeated root they blow up and cancel; the roots are O(1) here,
  // so a separation of 1e-6 would already cost about 12 of the 16 digits.
  std::array<Complex, 4> weight{};
  for (std::size_t i = 0; i < 4; ++i) {
    Complex z_prod = 1.0;
    for (std::size_t j = 0; j < 4; ++j)
      if (j != i) z_prod *= zeta[j] - zeta[i];
    if (std::abs(z_prod) < 1e-6) {
      std::ostringstream os;
      os.precision(17);
      os << "capillary-wave reference: the quartic has a (near) repeated root at eps = nu k^2/omega0 = "
         << eps << "; Prosperetti's closed form needs distinct roots";
      throw NumericalError(os.str());
    }
    weight[i] = zeta[i] / (z_prod * (zeta[i] * zeta[i] - eps));
  }
  const double lead_weight =
      4.0 * (1.0 - 4.0 * beta) * eps * eps / (8.0 * (1.0 - 4.0 * beta) * eps * eps + 1.0);

  std::vector<double> amplitude;
  amplitude.reserve(times.size());
  for (double t : times) {
    const double tau = omega0 * t;
    const double sqrt_tau = std::sqrt(tau);
    const double decay = std::exp(-eps * tau);
    Complex sum = lead_weight * std::erfc(std::sqrt(eps * tau));
    for (std::size_t i = 0; i < 4; ++i)
      sum += weight[i] * scaled_erfc_term(zeta[i], eps, tau, sqrt_tau, decay);
    const double a = p.amplitude * sum.real();  // the imaginary part is round-off
    if (!std::isfinite(a)) {
      std::ostringstream os;
      os.precision(17);
      os << "capillary-wave reference: amplitude is not finite at t = " << t;
      throw NumericalError(os.str());
    }
    amplitude.push_back(a);
  }
  return amplitude;
}

}  // namespace mlpgr::postproc
