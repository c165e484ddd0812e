#include "mlpgr/viscous.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "mlpgr/errors.hpp"
#include "mlpgr/wls.hpp"

namespace mlpgr {

namespace {

/// The coefficients a caller of one_sided_stencil reads (wls_quadratic computes only those).
enum class Need { gradient, laplacian, both };

/// The particles of one_sided_stencil and their offsets x_j - x_i, in neighbour order.
void gather_stencil(const ParticleSet& particles, const Domain& domain,
                    std::span<const std::int32_t> neighbours, std::size_t i, int phase, double support,
                    std::vector<Vec2>& offsets, std::vector<std::int32_t>& used) {
  offsets.clear();
  used.clear();
  for (std::int32_t j : neighbours) {
    const Kind kj = particles.kind[j];
    if (kj == Kind::dummy) continue;
    if (kj == Kind::fluid && phase >= 0 && particles.phase[j] != phase && !particles.is_interface(j)) continue;
    const Vec2 d = domain.delta(particles.position[i], particles.position[j]);
    if (d.squaredNorm() >= support * support) continue;
    offsets.push_back(d);
    used.push_back(j);
  }
}

/// The one-sided stencil of velocity_derivatives: offsets, particles and quadratic WLS gradient and/or
/// Laplacian coefficients (as `need` says) in the scratch buffers. False when the stencil is singular.
bool one_sided_stencil(const ParticleSet& particles, const Domain& domain,
                       std::span<const std::int32_t> neighbours, std::size_t i, int phase, double support,
                       VelocityScratch& s, Need need) {
  gather_stencil(particles, domain, neighbours, i, phase, support, s.offsets, s.used);
  const bool grad = need != Need::laplacian, lap = need != Need::gradient;
  s.lap.resize(lap ? s.offsets.size() : 0);
  s.grad.resize(grad ? s.offsets.size() : 0);
  return wls_quadratic(s.offsets, support, s.grad, s.lap);
}

/// The stencil of velocity_laplacian (and laplacian_stencils) at fluid particle i, in the scratch
/// buffers. Interface particles see both sides (their velocity is continuous across the
/// interface); every other particle its own phase plus the interface particles, which bound its
/// stencil as the wall particles do. A one-sided stencil with no such boundary row makes the
/// explicit viscous step unstable (measured: growth at a rate ~ nu / dx^2 at a flat interface).
/// A thin filament of one phase has too few particles of its own: it takes both phases' velocities
/// (continuous across the interface) rather than stop. False when that is singular too.
bool laplacian_stencil(const ParticleSet& particles, const Domain& domain,
                       std::span<const std::int32_t> neighbours, std::size_t i, double support,
                       VelocityScratch& s) {
  const int phase = particles.is_interface(i) ? -1 : particles.phase[i];
  return one_sided_stencil(particles, domain, neighbours, i, phase, support, s, Need::laplacian) ||
         (phase >= 0 && one_sided_stencil(particles, domain, neighbours, i, -1, support, s, Need::laplacian));
}

[[noreturn]] void throw_singular_laplacian(std::int64_t id) {
  throw NumericalError("viscous Laplacian: singular least-squares stencil at particle " + std::to_string(id) +
                       " (too few neighbours of its phase)");
}

}  // namespace

bool velocity_derivatives(const ParticleSet& particles, const Domain& domain, std::span<const std::int32_t> neighbours,
                          std::size_t i, int phase, double support, VelocityScratch& s, Mat2& grad, Vec2& lap,
                          double max_support) {
  grad.setZero();
  lap.setZero();
  if (!one_sided_stencil(particles, domain, neighbours, i, phase, support, s, Need::both)) return false;
  const double bound = kMaxOneSidedLaplacianWeight / (support * support);
  for (double radius = support; radius < max_support;) {
    double weight = 0.0;
    for (const double l : s.lap) weight += std::abs(l);
    if (weight <= bound) break;
    const double narrower = radius;
    radius = std::min(1.1 * radius, max_support);
    // The wider stencil holds the narrower one's points; should it still fail, keep the narrower.
    if (!one_sided_stencil(particles, domain, neighbours, i, phase, radius, s, Need::both)) {
      one_sided_stencil(particles, domain, neighbours, i, phase, narrower, s, Need::both);
      break;
    }
  }
  const Vec2& ui = particles.velocity[i];
  for (std::size_t k = 0; k < s.used.size(); ++k) {
    const Vec2 du = particles.velocity[s.used[k]] - ui;
    lap += s.lap[k] * du;
    grad += du * s.grad[k].transpose();
  }
  return true;
}

bool tangential_stress_map(const ParticleSet& particles, const Domain& domain, std::span<const std::int32_t> neighbours,
                           std::size_t i, const Vec2& normal, const std::array<double, 2>& mu, double support,
                           VelocityScratch& s, TangentialStressMap& map) {
  const Vec2 t(-normal.y(), normal.x());
  // Phase a's traction t . (G + G^T) n, with G = sum_k (u_k - u_i) g_k^T and u_i = u_n n + u_t t,
  // is mu_a (sum_k u_k . (t g_k.n + n g_k.t) - u_n sum_k g_k.t - u_t sum_k g_k.n). Equal tractions
  // give u_t = (mu_1 r_1 - mu_0 r_0) / (mu_1 c_1 - mu_0 c_0) with c_a = sum_k g_k.n; that
  // denominator is positive for one-sided stencils (phase 1 on the +n side, phase 0 on the other).
  map.index.clear();
  map.weight.clear();
  double coef[2] = {0.0, 0.0};
  double normal_coef = 0.0;
  for (int a = 0; a < 2; ++a) {
    if (!one_sided_stencil(particles, domain, neighbours, i, a, support, s, Need::gradient)) return false;
    const double sign = a == 1 ? mu[1] : -mu[0];
    for (std::size_t k = 0; k < s.used.size(); ++k) {
      const Vec2& g = s.grad[k];
      map.index.push_back(s.used[k]);
      map.weight.push_back(sign * (g.dot(normal) * t + g.dot(t) * normal));
      coef[a] += g.dot(normal);
      normal_coef -= sign * g.dot(t);
    }
  }
  const double denom = mu[1] * coef[1] - mu[0] * coef[0];
  if (!(denom > 0.25 * (mu[0] + mu[1]) / support)) return false;
  for (Vec2& w : map.weight) w /= denom;
  map.normal_weight = normal_coef / denom;
  return true;
}

void velocity_laplacian(const ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours,
                        double support, std::span<Vec2> lap_u) {
  const std::int64_t n = static_cast<std::int64_t>(particles.size());
  constexpr int L = detail::kWlsLanes;
  constexpr std::int64_t kChunk = 64;
  const std::int64_t chunks = (n + kChunk - 1) / kChunk;
  bool failed = false;
  std::int64_t failed_id = -1;
#pragma omp parallel
  {
    VelocityScratch scratch;
    // The first stencil of laplacian_stencil (the particle's own phase and the interface, or both
    // phases at an interface particle) of up to L fluid particles at once, in the WLS lanes. A
    // stencil they decline goes through laplacian_stencil and wls_quadratic, which give the lanes'
    // bits wherever the lanes accept (detail::wls_quadratic_lanes).
    std::array<std::vector<Vec2>, L> offsets;
    std::array<std::vector<std::int32_t>, L> used;
    detail::WlsLanes wls;
    std::int64_t batch[L];
#pragma omp for schedule(dynamic, 1)
    for (std::int64_t chunk = 0; chunk < chunks; ++chunk) {
      const std::int64_t end = std::min(n, (chunk + 1) * kChunk);
      std::int64_t next = chunk * kChunk;
      while (next < end) {
        int lanes = 0;
        for (; next < end && lanes < L; ++next) {
          lap_u[next].setZero();
          if (particles.kind[next] != Kind::fluid) continue;
          const int phase = particles.is_interface(next) ? -1 : particles.phase[next];
          gather_stencil(particles, domain, neighbours.of(next), next, phase, support, offsets[lanes],
                         used[lanes]);
          batch[lanes++] = next;
        }
        if (lanes == 0) break;
        wls.fit(offsets, lanes, support, false, true);
        for (int l = 0; l < lanes; ++l) {
          const std::int64_t i = batch[l];
          const Vec2& ui = particles.velocity[i];
          if (wls.ok[l]) {
            for (std::size_t k = 0; k < used[l].size(); ++k) {
              lap_u[i] += wls.laplacian(k, l) * (particles.velocity[used[l][k]] - ui);
            }
            continue;
          }
          if (!laplacian_stencil(particles, domain, neighbours.of(i), i, support, scratch)) {
#pragma omp critical
            {
              if (!failed || particles.id[i] < failed_id) failed_id = particles.id[i];
              failed = true;
            }
            continue;
          }
          for (std::size_t k = 0; k < scratch.used.size(); ++k) {
            lap_u[i] += scratch.lap[k] * (particles.velocity[scratch.used[k]] - ui);
          }
        }
      }
    }
  }
  if (failed) throw_singular_laplacian(failed_id);
}

void laplacian_stencils(const ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours,
                        double support, LaplacianStencils& out) {
  const std::int64_t n = static_cast<std::int64_t>(particles.size());
  // A stencil is a subset of the neighbour list: each particle's stencil goes first into its
  // list's range (no allocation per particle), then the ranges are packed in particle order.
  const std::size_t capacity = neighbours.indices.size();
  std::vector<std::int32_t> index(capacity);
  std::vector<double> weight(capacity);
  std::vector<std::int64_t> count(n, 0);
  bool failed = false;
  std::int64_t failed_id = -1;
#pragma omp parallel
  {
    VelocityScratch scratch;
#pragma omp for schedule(dynamic, 64)
    for (std::int64_t i = 0; i < n; ++i) {
      if (particles.kind[i] != Kind::fluid) continue;
      if (!laplacian_stencil(particles, domain, neighbours.of(i), i, support, scratch)) {
#pragma omp critical
        {
          if (!failed || particles.id[i] < failed_id) failed_id = particles.id[i];
          failed = true;
        }
        continue;
      }
      const std::int64_t start = neighbours.offsets[i];
      count[i] = static_cast<std::int64_t>(scratch.used.size());
      std::copy(scratch.used.begin(), scratch.used.end(), index.begin() + start);
      std::copy(scratch.lap.begin(), scratch.lap.end(), weight.begin() + start);
    }
  }
  if (failed) throw_singular_laplacian(failed_id);
  out.offsets.assign(n + 1, 0);
  for (std::int64_t i = 0; i < n; ++i) out.offsets[i + 1] = out.offsets[i] + count[i];
  out.index.resize(out.offsets[n]);
  out.weight.resize(out.offsets[n]);
#pragma omp parallel for schedule(static)
  for (std::int64_t i = 0; i < n; ++i) {
    const std::int64_t from = neighbours.offsets[i];
    std::copy(index.begin() + from, index.begin() + from + count[i], out.index.begin() + out.offsets[i]);
    std::copy(weight.begin() + from, weight.begin() + from + count[i], out.weight.begin() + out.offsets[i]);
  }
}

}  // namespace mlpgr
