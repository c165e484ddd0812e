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

/// The neighbour criterion |d| <= radius (inclusive), written once so that every caller (and the
/// brute-force checks in the tests) takes the same floating-point decision for pairs exactly at the radius.
/// d is the minimum-image displacement Domain::delta(x_i, x_j).
[[nodiscard]] inline bool within_radius(const Vec2& d, double radius) {
  return d.x() * d.x() + d.y() * d.y() <= radius * radius;
}

/// A cell list over a set of points. On a non-periodic axis the grid spans the points' bounding box
/// (dummy particles lie outside the domain); on a periodic axis it tiles the period exactly and
/// points are wrapped into it.
class CellList {
 public:
  /// cell_size must be > 0; on a periodic axis the cell count is floor(length / cell_size) (at least 1),
  /// so cells there are slightly larger than cell_size. Throws InputError on a bad cell size or a
  /// periodic axis of non-positive length.
  CellList(const Domain& domain, double cell_size);

  /// Sorts the points into cells (a counting sort, O(N)). The cell list keeps its own copy of the
  /// coordinates, so points need not outlive the call. Throws InputError on a non-finite coordinate
  /// or more than INT32_MAX points. If the bounding box would need more than about 4 N + 1024 cells
  /// (a few points very far apart), the cells are coarsened by factors of 2: results are unchanged,
  /// only the cost per query grows.
  void build(std::span<const Vec2> points);

  /// Appends to out the indices j (sorted, increasing) with |delta(x, points[j])| <= radius, tested
  /// with within_radius. Any radius >= 0 is correct; the cost grows as (radius / cell size)^2, so use
  /// radius <= cell size. skip is excluded (use -1 to keep all). On a periodic axis whose period is
  /// short compared with the radius each point is still reported once, at its minimum image.
  /// Throws InputError on a non-finite x or a negative radius.
  void query(const Vec2& x, double radius, std::int32_t skip, std::vector<std::int32_t>& out) const;

  /// The point indices of the last build grouped by cell (row by row, increasing within a cell):
  /// a permutation (as size_t, for ParticleSet::reorder) that puts neighbours close in memory.
  [[nodiscard]] std::span<const std::int32_t> points_in_cell_order() const { return cell_points_; }

  /// Number of points of the last build.
  [[nodiscard]] std::size_t point_count() const { return cell_points_.size(); }

  /// Cells along x and y of the last build (on a periodic axis before any build as well).
  [[nodiscard]] std::int64_t cells_x() const { return x_.count; }
  [[nodiscard]] std::int64_t cells_y() const { return y_.count; }

 private:
  /// One axis of the grid: cell k covers [origin + k width, origin + (k+1) width).
  struct Axis {
    bool periodic = false;
    double origin = 0.0;
    double length = 0.0;  ///< the period on a periodic axis, the bounding-box extent otherwise
    double width = 1.0;
    double inv_width = 1.0;
    std::int64_t count = 1;
    double scale = 0.0;           ///< largest |coordinate| seen, sets the round-off margin of queries
    double quarter_length = 0.0;  ///< period / 4 on a periodic axis
    bool all_inside = true;       ///< every point of the last build lies in [min, max) on this axis

    /// Cell of a coordinate already wrapped on a periodic axis, clamped into [0, count).
    [[nodiscard]] std::int64_t cell(double c) const;
  };

  /// Cells along one axis touched by [c - radius, c + radius]: count cells from first, modulo
  /// the cell count on a periodic axis, each at most once.
  struct Span1 {
    std::int64_t first = 0;
    std::int64_t count = 0;
  };
  [[nodiscard]] static Span1 cells_within(const Axis& a, double c, double radius);

  /// The periodic image shift shared by all points of cells [c_begin, c_end) of axis a seen from
  /// coordinate c: if exact, Domain::delta is (p - c) - shift for each of them, bit for bit.
  struct Image {
    bool exact;
    double shift;
  };
  [[nodiscard]] static Image image_of_run(const Axis& a, std::int64_t c_begin, std::int64_t c_end, double c,
                                          bool c_inside);
  /// Calls accept(j, in) for every candidate j in the cells near x, in cell order, with
  /// in = (j != skip && within_radius(delta(x, points[j]), radius)).
  template <class Accept>
  void visit(const Vec2& x, double radius, std::int32_t skip, Accept&& accept) const;
  void query_unchecked(const Vec2& x, double radius, std::int32_t skip, std::vector<std::int32_t>& out) const;

  friend void find_neighbours(const CellList& cells, std::span<const Vec2> points, double radius,
                              NeighbourList& out);

  Domain domain_;
  double cell_size_;
  Axis x_, y_;
  std::vector<std::int64_t> cell_start_{0, 0};  ///< CSR over cells, size cells_x * cells_y + 1
  std::vector<std::int32_t> cell_points_;       ///< point indices, increasing within each cell
  std::vector<Vec2> cell_positions_;            ///< the original coordinates, in cell_points_ order
  std::vector<std::int64_t> point_cell_;        ///< scratch of build: cell of each point
};

/// All pairs within radius (|d| <= radius, minimum image on periodic axes), OpenMP-parallel over
/// particles. Deterministic: the result does not depend on the thread count. radius must be > 0.
NeighbourList find_neighbours(std::span<const Vec2> points, const Domain& domain, double radius);

/// The same into out, reusing its storage: no reallocation of the lists once they have reached their
/// size. (The cell list is still made afresh; keep a CellList and use the form below to avoid that.)
void find_neighbours(std::span<const Vec2> points, const Domain& domain, double radius, NeighbourList& out);

/// The same with a cell list already built over exactly these points (reuse it across steps, or
/// for several radii up to its cell size). Throws InputError if cells holds a different point count.
void find_neighbours(const CellList& cells, std::span<const Vec2> points, double radius, NeighbourList& out);

/// The same from a wider list instead of a search: `wide` holds the pairs within wide_radius of the
/// points at their positions `before`; the points are now at `points` (same order and count). If no
/// point has moved by more than (wide_radius - radius) / 2 (with a relative margin of 1e-9 for
/// round-off), every pair within radius now was in `wide`, and out becomes exactly
/// find_neighbours(points, domain, radius) (the same test, within_radius of Domain::delta, the same
/// order); it returns true. Otherwise it returns false and leaves out as it was. radius must be > 0.
bool narrow_neighbours(const NeighbourList& wide, double wide_radius, std::span<const Vec2> before,
                       std::span<const Vec2> points, const Domain& domain, double radius, NeighbourList& out);

}  // namespace mlpgr
