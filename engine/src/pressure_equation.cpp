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

/// Entry k * kMlsLanes + l of ox and oy: domain.delta(x[l], positions[nodes[k]]), as
/// Domain::delta computes it (the same operations), one node at a time over the lanes.
void fill_lanes(const Vec2* x, std::span<const Vec2> positions, const Domain& domain,
                std::span<const std::int32_t> nodes, double* ox, double* oy) {
  constexpr int L = detail::kMlsLanes;
  double lx[L], ly[L];
  for (int l = 0; l < L; ++l) {
    lx[l] = x[l].x();
    ly[l] = x[l].y();
  }
  const Vec2 length = domain.length();
  for (std::size_t k = 0; k < nodes.size(); ++k) {
    const Vec2& p = positions[nodes[k]];
    const double px = p.x(), py = p.y();
    double* rx = ox + k * L;
    double* ry = oy + k * L;
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      rx[l] = px - lx[l];
      ry[l] = py - ly[l];
    }
    if (domain.periodic_x) {
      for (int l = 0; l < L; ++l) rx[l] -= length.x() * std::round(rx[l] / length.x());
    }
    if (domain.periodic_y) {
      for (int l = 0; l < L; ++l) ry[l] -= length.y() * std::round(ry[l] / length.y());
    }
  }
}

}  // namespace

MlsBasis mls_at(const Vec2& x, std::span<const Vec2> positions, const Domain& domain,
                std::span<const std::int32_t> nodes, double support, const MlsOptions& options,
                MlpgrScratch& scratch, std::span<double> phi) {
  fill_offsets(x, positions, domain, nodes, scratch.offsets);
  return mls_shape(scratch.offsets, support, options, phi).basis;
}

void mls_centres(int count, const Vec2* x_rows, const std::int32_t* const* nodes, const std::size_t* sizes,
                 std::span<const Vec2> positions, const Domain& domain, double support,
                 const MlsOptions& options, MlpgrScratch& scratch, double* const* phi, MlsBasis* basis) {
  constexpr int L = detail::kMlsLanes;
  const auto alone = [&](int l) {
    basis[l] = mls_at(x_rows[l], positions, domain, std::span<const std::int32_t>(nodes[l], sizes[l]),
                      support, options, scratch, std::span<double>(phi[l], sizes[l]));
  };
  if (count < 2 || options.highest != MlsBasis::quadratic) {  // one row costs a whole group of lanes
    for (int l = 0; l < count; ++l) alone(l);
    return;
  }
  std::size_t n = 0;
  for (int l = 0; l < count; ++l) n = std::max(n, sizes[l]);
  scratch.lane_x.resize(n * L);
  scratch.lane_y.resize(n * L);
  scratch.lane_phi.resize(n * L);
  for (int l = 0; l < L; ++l) {
    const int row = std::min(l, count - 1);  // unused lanes repeat the last row
    for (std::size_t k = 0; k < n; ++k) {
      // Past its own nodes a lane gets offsets at twice the support: weight +0.
      const Vec2 d =
          k < sizes[row] ? domain.delta(x_rows[row], positions[nodes[row][k]]) : Vec2(2.0 * support, 0.0);
      scratch.lane_x[k * L + l] = d.x();
      scratch.lane_y[k * L + l] = d.y();
    }
  }
  bool ok[L] = {};
  detail::mls_quadratic_lanes(scratch.lane_x.data(), scratch.lane_y.data(), n, support, options,
                              scratch.lane_phi.data(), ok);
  for (int l = 0; l < count; ++l) {
    if (!ok[l]) {
      alone(l);
      continue;
    }
    for (std::size_t k = 0; k < sizes[l]; ++k) phi[l][k] = scratch.lane_phi[k * L + l];
    basis[l] = MlsBasis::quadratic;
  }
}

MlsBasis mlpgr_row(const Vec2& x_row, std::span<const Vec2> positions, const Domain& domain,
                   std::span<const std::int32_t> nodes, const MlpgrGeometry& geometry, MlpgrScratch& scratch,
                   std::span<double> lhs, std::span<double> centre, std::span<Vec2> flux,
                   const double* centre_phi, MlsBasis centre_basis) {
  const std::size_t m = nodes.size();
  const std::int32_t row_node = nodes.empty() ? -1 : nodes[0];
  const int nq = geometry.quadrature_points;

  // The N_q quadrature points, then the centre: point p < nq is x_q = x_row + R_I n_q, point nq is
  // x_row. The directions n_q depend on N_q only: the scratch keeps them from row to row (its size
  // is N_q), for the fits and for the flux below.
  std::vector<Vec2>& direction = scratch.directions;
  if (direction.size() != static_cast<std::size_t>(nq)) {
    direction.resize(static_cast<std::size_t>(nq));
    for (int q = 0; q < nq; ++q) {
      const double theta = 2.0 * std::numbers::pi * q / nq;
      direction[q] = Vec2(std::cos(theta), std::sin(theta));
    }
  }
  const auto point = [&](int p) -> Vec2 { return p == nq ? x_row : Vec2(x_row + geometry.subdomain * direction[p]); };
  const int points = centre_phi ? nq : nq + 1;  // the points to fit here
  // Shape functions of every point p: Phi_k(x_p) = src[p][k * stride[p]]. With the quadratic basis
  // the fits run kMlsLanes at a time (detail::mls_quadratic_lanes, the same bits as mls_shape) and
  // are read where the lanes left them (node-major, stride kMlsLanes) when they are one group;
  // with more groups each is copied out to scratch.phi[p * m + k] before the next. A point the
  // lanes decline, and every point when the basis is not quadratic, goes through mls_shape into
  // scratch.phi.
  constexpr int L = detail::kMlsLanes;
  scratch.phi.resize(static_cast<std::size_t>(nq + 1) * m);
  std::vector<MlsBasis>& basis = scratch.basis;
  basis.assign(static_cast<std::size_t>(nq + 1), MlsBasis::quadratic);
  std::vector<const double*>& src = scratch.point_phi;
  std::vector<std::size_t>& stride = scratch.point_stride;
  src.assign(static_cast<std::size_t>(nq + 1), nullptr);
  stride.assign(static_cast<std::size_t>(nq + 1), 1);
  if (centre_phi) {
    src[nq] = centre_phi;
    basis[nq] = centre_basis;
  }
  const bool lanes = geometry.mls.highest == MlsBasis::quadratic;
  const bool one_group = lanes && points <= L;
  for (int first = 0; first < points; first += lanes ? L : 1) {
    // A lone point (the centre, after the 8 quadrature points of the default) costs a whole group
    // of lanes; mls_shape gives it the same bits for less.
    const int left = points - first;
    const int count = lanes && left > 1 ? std::min(L, left) : 0;
    bool ok[L] = {};
    if (count > 0) {
      scratch.lane_x.resize(m * L);
      scratch.lane_y.resize(m * L);
      scratch.lane_phi.resize(m * L);
      Vec2 x[L];
      for (int l = 0; l < L; ++l)
        x[l] = point(first + std::min(l, count - 1));  // unused lanes repeat the last point
      fill_lanes(x, positions, domain, nodes, scratch.lane_x.data(), scratch.lane_y.data());
      detail::mls_quadratic_lanes(scratch.lane_x.data(), scratch.lane_y.data(), m, geometry.support, geometry.mls,
                                  scratch.lane_phi.data(), ok);
    }
    for (int l = 0; l < std::max(count, 1); ++l) {
      const int p = first + l;
      double* phi = scratch.phi.data() + static_cast<std::size_t>(p) * m;
      src[p] = phi;
      if (count > 0 && ok[l]) {
        if (one_group) {
          src[p] = scratch.lane_phi.data() + l;
          stride[p] = L;
        } else {
          for (std::size_t k = 0; k < m; ++k) phi[k] = scratch.lane_phi[k * L + l];
        }
      } else {
        basis[p] = mls_at(point(p), positions, domain, nodes, geometry.support, geometry.mls, scratch,
                          std::span<double>(phi, m));
      }
    }
  }

  // Node by node, the points in order: each lhs[k] and flux[k] is the sum over q = 0 .. N_q - 1 it
  // was when the points were summed one after the other.
  MlsBasis worst = MlsBasis::quadratic;
  for (int p = 0; p <= nq; ++p) worst = std::max(worst, basis[p]);
  const double inv_nq = 1.0 / nq;
  const bool mls_centre = geometry.centre == CentreTerm::mls;
  const double* centre_src = src[nq];
  const std::size_t centre_stride = stride[nq];
  for (std::size_t k = 0; k < m; ++k) {
    double l_k = 0.0;
    Vec2 f_k = Vec2::Zero();
    for (int q = 0; q < nq; ++q) {
      const double v = inv_nq * src[q][k * stride[q]];
      l_k += v;
      f_k += v * direction[q];
    }
    const double phi_c = centre_src[k * centre_stride];
    if (mls_centre) {
      l_k -= phi_c;
    } else if (nodes[k] == row_node) {
      l_k -= 1.0;
    }
    lhs[k] = l_k;
    if (!flux.empty()) flux[k] = f_k;
    if (!centre.empty()) centre[k] = phi_c;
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
