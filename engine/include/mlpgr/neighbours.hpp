#pragma once
/// Neighbour search with a uniform cell list (cell size >= search radius), periodic in x and/or y
/// through the Domain's minimum image. Lists are stored compactly (CSR) and sorted by index, so every
/// kernel that walks them sums in a fixed order whatever the thread count.
#include <cstdint>
#include <span>
#include <vector>

#include "mlpgr/geometry.hpp"

namespace mlpgr {

/// Compressed neighbour lists: the neighbours of i are indices[offsets[i] .. offsets[i+1]),
/// in increasing index order. A particle is never its own neighbour.
struct NeighbourList {
  std::vector<std::int64_t> offsets{0};
  std::vector<std::int32_t> indices;

  [[nodiscard]] std::size_t size() const { return offsets.size() - 1; }
  [[nodiscard]] std::span<const std::int32_t> of(std::size_t i) const {
    return {indices.data() + offsets[i], static_cast<std::size_t>(offsets[i + 1] - offsets[i])};
  }
};

/// A cell list over a set of points. On a non-periodic axis the grid spans the points' bounding box
/// (dummy particles lie outside the domain); on a periodic axis it tiles the period exactly and
/// points are wrapped into it.
class CellList {
 public:
  /// cell_size must be > 0; on a periodic axis the cell count is floor(length / cell_size) (at least 1),
  /// so cells there are slightly larger than cell_size.
  CellList(const Domain& domain, double cell_size);

  void build(std::span<const Vec2> points);

  /// Appends to out the indices j (sorted, increasing) with |delta(x, points[j])| <= radius.
  /// radius must not exceed the cell size. skip is excluded (use -1 to keep all).
  void query(const Vec2& x, double radius, std::int32_t skip, std::vector<std::int32_t>& out) const;

 private:
  [[nodiscard]] std::int64_t cell_x(double x) const;
  [[nodiscard]] std::int64_t cell_y(double y) const;

  Domain domain_;
  double cell_size_;
  Vec2 origin_;
  std::int64_t nx_ = 1, ny_ = 1;
  std::span<const Vec2> points_;
  std::vector<std::int64_t> cell_start_;
  std::vector<std::int32_t> cell_points_;
};

/// All pairs within radius (|d| <= radius, minimum image on periodic axes), OpenMP-parallel over
/// particles. Deterministic: the result does not depend on the thread count.
NeighbourList find_neighbours(std::span<const Vec2> points, const Domain& domain, double radius);

}  // namespace mlpgr
