#pragma once
/// The particle state as a structure of arrays. Every per-particle field lives here, and one function
/// (ParticleSet::reorder) permutes all of them together, so no field can fall out of step.
#include <cstdint>
#include <span>
#include <vector>

#include "mlpgr/geometry.hpp"

namespace mlpgr {

/// What a particle is. Fluid particles move; wall particles lie on a solid wall and carry the
/// Neumann pressure rows; dummy particles sit outside the wall to complete the supports.
enum class Kind : std::uint8_t { fluid = 0, wall = 1, dummy = 2 };

/// Flag bits of ParticleSet::flags.
namespace flag {
inline constexpr std::uint8_t interface = 1u << 0;  ///< carries two pressures (seed §3)
}

class ParticleSet {
 public:
  // One entry per particle in every vector.
  std::vector<std::int64_t> id;        ///< stable identifier, survives reordering
  std::vector<Vec2> position;          ///< x
  std::vector<Vec2> velocity;          ///< u
  std::vector<double> pressure;        ///< p of the particle's own phase
  std::vector<double> pressure_other;  ///< p of the other phase (interface particles only, else 0)
  std::vector<std::uint8_t> phase;     ///< fluid index (0, 1, ...)
  std::vector<Kind> kind;
  std::vector<std::uint8_t> flags;  ///< bits of namespace flag

  [[nodiscard]] std::size_t size() const { return id.size(); }

  /// Appends one particle; its id is new_id, or the next free one (next_id(), a scan of every id)
  /// when new_id < 0; pressures 0, flags 0. Callers that add many pass the ids themselves.
  std::size_t add(const Vec2& x, const Vec2& u, std::uint8_t phase, Kind kind, std::int64_t new_id = -1);

  /// Resizes every field (new entries zeroed, ids continued).
  void resize(std::size_t n);

  /// Permutes all fields together: afterwards field[i] == old field[order[i]].
  /// Throws InputError unless order is a permutation of 0..size()-1.
  void reorder(std::span<const std::size_t> order);

  /// Checks that all fields have the same length; throws InputError naming the field otherwise.
  void check_consistent() const;

  /// One more than the largest id in use (0 for an empty set).
  [[nodiscard]] std::int64_t next_id() const;

  [[nodiscard]] bool is_interface(std::size_t i) const { return (flags[i] & flag::interface) != 0; }
};

}  // namespace mlpgr
