#pragma once
/// The MLPG_R pressure equation (method-notes §3.1-3.2, seed Eq. 4 in weak form).
///
/// For particle I with sub-domain radius R_I and N_q points x_q = x_I + R_I n_q on its circle,
/// the Rankine-source weak form of lap p = f reduces to (MLPG_R-1/-2 of method-notes)
///   (1/N_q) sum_q p^h(x_q) - p^h(x_I) = -int_{Omega_I} phi_I f dOmega,   phi_I = ln(r/R_I)/(2 pi),
/// and for the projection's f = (rho/dt) div u* the right side becomes the boundary form
///   (rho R_I / (2 dt)) (1/N_q) sum_q u*^h(x_q) . n_q.
/// p^h and u*^h are MLS approximations (mls.hpp) over nodal parameters; the centre term is taken
/// by MLS too, which method-notes §3.5 found both more accurate and better conditioned.
#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "mlpgr/geometry.hpp"
#include "mlpgr/case.hpp"
#include "mlpgr/mls.hpp"

namespace mlpgr {

struct MlpgrGeometry {
  double support = 0;    ///< MLS support radius r_s (absolute)
  double subdomain = 0;  ///< R_I (absolute)
  int quadrature_points = 8;
  MlsOptions mls;
  CentreTerm centre = CentreTerm::mls;  ///< p^h(x_I) by MLS, or the row's own nodal unknown
};

/// Reusable buffers for one thread; no allocation once they have grown.
struct MlpgrScratch {
  std::vector<Vec2> offsets;
  std::vector<double> phi;
  std::vector<std::int32_t> nodes;
  std::vector<double> lane_x, lane_y, lane_phi;  ///< mlpgr_row's kMlsLanes fits at a time
  std::vector<MlsBasis> basis;
  std::vector<const double*> point_phi;  ///< mlpgr_row: where each point's shape functions are
  std::vector<std::size_t> point_stride;
  std::vector<Vec2> directions;  ///< n_q of mlpgr_row's quadrature points (N_q entries, kept between rows)
};

/// Coefficients of one MLPG_R row over `nodes` (indices into `positions`; nodes[0] is the row
/// particle itself):
///   lhs[k]    = (1/N_q) sum_q Phi_k(x_q) - Phi_k(x_I)      (CentreTerm::mls)
///   lhs[k]    = (1/N_q) sum_q Phi_k(x_q) - [k = 0]         (CentreTerm::nodal)
///   centre[k] = Phi_k(x_I)              (for the post-solve p_I = p^h(x_I); may be empty)
///   flux[k]   = (1/N_q) sum_q Phi_k(x_q) n_q   (so the velocity term is sum_k flux[k] . u*_k; may be empty)
/// Returns the worst (highest-numbered) MLS basis used over the N_q + 1 evaluations.
/// centre_phi, when given, holds Phi_k(x_I) already (m entries, from mls_centres, which batches the
/// centres of several rows), and centre_basis the basis it was fitted with; the row then fits only
/// its N_q quadrature points.
MlsBasis mlpgr_row(const Vec2& x_row, std::span<const Vec2> positions, const Domain& domain,
                   std::span<const std::int32_t> nodes, const MlpgrGeometry& geometry, MlpgrScratch& scratch,
                   std::span<double> lhs, std::span<double> centre, std::span<Vec2> flux,
                   const double* centre_phi = nullptr, MlsBasis centre_basis = MlsBasis::quadratic);

/// MLS shape functions at the centres of `count` rows (at most detail::kMlsLanes) at once: row l
/// has the point x_rows[l], the nodes nodes[l][0 .. sizes[l]) and the output phi[l] (sizes[l]
/// entries); basis[l] is the basis used. Each is bit for bit what mls_at gives for that row alone:
/// with the quadratic basis the rows are lanes of one detail::mls_quadratic_lanes call, the shorter
/// node lists padded with nodes outside the support (weight +0, which leaves every sum as it is).
/// mlpgr_row's N_q = 8 quadrature points fill the lanes, and a ninth lane, the row's centre, would
/// double the instructions of every step of the fit.
void mls_centres(int count, const Vec2* x_rows, const std::int32_t* const* nodes, const std::size_t* sizes,
                 std::span<const Vec2> positions, const Domain& domain, double support,
                 const MlsOptions& options, MlpgrScratch& scratch, double* const* phi, MlsBasis* basis);

/// MLS shape functions of `nodes` at an arbitrary point x (for Dirichlet rows and for sampling).
MlsBasis mls_at(const Vec2& x, std::span<const Vec2> positions, const Domain& domain,
                std::span<const std::int32_t> nodes, double support, const MlsOptions& options,
                MlpgrScratch& scratch, std::span<double> phi);

/// -int_{Omega_I} phi_I f dOmega for a given source f, by a Gauss rule for the logarithmic weight
/// in r and N_q equispaced angles: the right side of MLPG_R-1 for lap p = f (manufactured solutions).
double mlpgr_source_integral(const Vec2& x_row, double subdomain, int quadrature_points,
                             const std::function<double(const Vec2&)>& f);

}  // namespace mlpgr
