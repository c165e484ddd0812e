#include "mlpgr/particles.hpp"

#include <algorithm>
#include <string>

#include "mlpgr/errors.hpp"

namespace mlpgr {

namespace {

template <class T>
void permute(std::vector<T>& field, std::span<const std::size_t> order) {
  std::vector<T> out(field.size());
  for (std::size_t i = 0; i < order.size(); ++i) out[i] = field[order[i]];
  field.swap(out);
}

}  // namespace

std::int64_t ParticleSet::next_id() const {
  // After a reorder the last slot need not hold the largest id, so scan.
  std::int64_t largest = -1;
  for (std::int64_t v : id) largest = std::max(largest, v);
  return largest + 1;
}

std::size_t ParticleSet::add(const Vec2& x, const Vec2& u, std::uint8_t phase_index, Kind particle_kind,
                             std::int64_t new_id) {
  id.push_back(new_id >= 0 ? new_id : next_id());
  position.push_back(x);
  velocity.push_back(u);
  pressure.push_back(0.0);
  pressure_other.push_back(0.0);
  phase.push_back(phase_index);
  kind.push_back(particle_kind);
  flags.push_back(0);
  return id.size() - 1;
}

void ParticleSet::resize(std::size_t n) {
  const std::size_t old = id.size();
  std::int64_t next = next_id();
  id.resize(n);
  for (std::size_t i = old; i < n; ++i) id[i] = next++;
  position.resize(n, Vec2::Zero());
  velocity.resize(n, Vec2::Zero());
  pressure.resize(n, 0.0);
  pressure_other.resize(n, 0.0);
  phase.resize(n, 0);
  kind.resize(n, Kind::fluid);
  flags.resize(n, 0);
}

void ParticleSet::reorder(std::span<const std::size_t> order) {
  const std::size_t n = size();
  if (order.size() != n) {
    throw InputError("ParticleSet::reorder: order has " + std::to_string(order.size()) + " entries for " +
                     std::to_string(n) + " particles");
  }
  std::vector<char> seen(n, 0);
  for (std::size_t k : order) {
    if (k >= n || seen[k]) throw InputError("ParticleSet::reorder: order is not a permutation");
    seen[k] = 1;
  }
  permute(id, order);
  permute(position, order);
  permute(velocity, order);
  permute(pressure, order);
  permute(pressure_other, order);
  permute(phase, order);
  permute(kind, order);
  permute(flags, order);
}

void ParticleSet::check_consistent() const {
  const std::size_t n = id.size();
  auto check = [n](std::size_t m, const char* name) {
    if (m != n) {
      throw InputError(std::string("ParticleSet: field ") + name + " has " + std::to_string(m) +
                       " entries, id has " + std::to_string(n));
    }
  };
  check(position.size(), "position");
  check(velocity.size(), "velocity");
  check(pressure.size(), "pressure");
  check(pressure_other.size(), "pressure_other");
  check(phase.size(), "phase");
  check(kind.size(), "kind");
  check(flags.size(), "flags");
}

}  // namespace mlpgr
