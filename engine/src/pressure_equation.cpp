#include "mlpgr/pressure_equation.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace mlpgr {

namespace {

void fill_offsets(const Vec2& x, std::span<const Vec2> positions, const Domain& domain,
                  std::span<const std::int32_t> nodes, std::vector<Vec2>& offsets) {
  offsets.resize(nodes.size());
  for (std::size_t k = 0; k < nodes.size(); ++k) offsets[k] = domain.delta(x, positions[nodes[k]]);
}

}  // namespace

MlsBasis mls_at(const Vec2& x, std::span<const Vec2> positions, const Domain& domain,
                std::span<const std::int32_t> nodes, double support, const MlsOptions& options,
                MlpgrScratch& scratch, std::span<double> phi) {
  fill_offsets(x, positions, domain, nodes, scratch.offsets);
  return mls_shape(scratch.offsets, support, options, phi).basis;
}

MlsBasis mlpgr_row(const Vec2& x_row, std::span<const Vec2> positions, const Domain& domain,
                   std::span<const std::int32_t> nodes, const MlpgrGeometry& geometry, MlpgrScratch& scratch,
                   std::span<double> lhs, std::span<double> centre, std::span<Vec2> flux) {
  const std::size_t m = nodes.size();
  const std::int32_t row_node = nodes.empty() ? -1 : nodes[0];
  const int nq = geometry.quadrature_points;
  scratch.phi.resize(m);
  std::fill(lhs.begin(), lhs.end(), 0.0);
  for (auto& f : flux) f.setZero();

  MlsBasis worst = MlsBasis::quadratic;
  const double inv_nq = 1.0 / nq;
  for (int q = 0; q < nq; ++q) {
    const double theta = 2.0 * std::numbers::pi * q / nq;
    const Vec2 n_q(std::cos(theta), std::sin(theta));
    const Vec2 x_q = x_row + geometry.subdomain * n_q;
    const MlsBasis b = mls_at(x_q, positions, domain, nodes, geometry.support, geometry.mls, scratch, scratch.phi);
    worst = std::max(worst, b);
    for (std::size_t k = 0; k < m; ++k) {
      lhs[k] += inv_nq * scratch.phi[k];
      if (!flux.empty()) flux[k] += (inv_nq * scratch.phi[k]) * n_q;
    }
  }
  const MlsBasis b = mls_at(x_row, positions, domain, nodes, geometry.support, geometry.mls, scratch, scratch.phi);
  worst = std::max(worst, b);
  for (std::size_t k = 0; k < m; ++k) {
    if (geometry.centre == CentreTerm::mls) {
      lhs[k] -= scratch.phi[k];
    } else if (nodes[k] == row_node) {
      lhs[k] -= 1.0;
    }
    if (!centre.empty()) centre[k] = scratch.phi[k];
  }
  return worst;
}

double mlpgr_source_integral(const Vec2& x_row, double subdomain, int quadrature_points,
                             const std::function<double(const Vec2&)>& f) {
  // -int phi f dOmega = (1/2pi) int_0^{2pi} int_0^R (-ln(r/R)) f r dr dtheta
  //                   = R^2 (1/2pi) int_0^{2pi} int_0^1 (-s ln s) f(x + sR e) ds dtheta.
  // Radial rule: 4-point Gauss rule for the weight -s ln s on [0, 1] (exact for polynomials of
  // degree 7; nodes and weights from the Stieltjes procedure), so the logarithm costs no accuracy.
  static constexpr double node[4] = {0.0982842231099951, 0.3296928022511537, 0.6212398652951766,
                                     0.8742191105744958};
  static constexpr double weight[4] = {0.0395005691977792, 0.1013152671634151, 0.0854811958510110,
                                       0.0237029677877947};
  double sum = 0.0;
  for (int q = 0; q < quadrature_points; ++q) {
    const double theta = 2.0 * std::numbers::pi * q / quadrature_points;
    const Vec2 e(std::cos(theta), std::sin(theta));
    for (int k = 0; k < 4; ++k) sum += weight[k] * f(x_row + (node[k] * subdomain) * e);
  }
  return subdomain * subdomain * sum / quadrature_points;
}

}  // namespace mlpgr
