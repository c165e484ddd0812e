#include "mlpgr/neighbours.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "mlpgr/errors.hpp"

namespace mlpgr {

// Cell list (the "chaining mesh" of Hockney & Eastwood, Computer Simulation Using Particles; the
// FILLCELL/FINDDDR step of the reference code, ../shared/method/method-notes.md, step 1): points are
// binned into square cells no smaller than the search radius, and a query visits only the cells that
// the interval [x - r, x + r] touches on each axis. Periodic axes are tiled by a whole number of cells
// and a candidate is accepted on its minimum-image displacement, so periodic neighbours are the real
// particles, never ghost copies.
//
// Robustness: the cells visited are computed from the end points of [x - r - m, x + r + m] with the
// same monotone floating-point map as the binning, widened by a round-off margin m, so a point whose
// computed distance is <= r can never sit in a cell that is not visited, even when it lies exactly on a
// cell boundary, on the period boundary or exactly r away. On a periodic axis the visited cells are
// taken modulo the cell count and never more than once, so with fewer than 3 cells per period no
// neighbour is counted twice.

namespace {

// Largest cell count along one axis before the product is checked (keeps the product in int64).
constexpr std::int64_t kMaxCellsPerAxis = std::int64_t{1} << 26;

// Relative round-off margin of the visited interval: far above the few ulps that binning, wrap and
// minimum image can lose, far below a cell.
constexpr double kMarginRelative = 1e-12;

std::int64_t cells_for(double length, double width, bool periodic) {
  const double t = std::floor(length / width);
  const double n = periodic ? std::max(1.0, t) : t + 1.0;
  return static_cast<std::int64_t>(std::min(n, static_cast<double>(kMaxCellsPerAxis)));
}

}  // namespace

std::int64_t CellList::Axis::cell(double c) const {
  const double t = (c - origin) * inv_width;
  if (!(t >= 0.0)) return 0;
  if (t >= static_cast<double>(count)) return count - 1;
  return std::min(static_cast<std::int64_t>(t), count - 1);
}

CellList::CellList(const Domain& domain, double cell_size) : domain_(domain), cell_size_(cell_size) {
  if (!(std::isfinite(cell_size) && cell_size > 0.0)) {
    throw InputError("CellList: cell size must be finite and > 0, got " + std::to_string(cell_size));
  }
  auto setup = [&](Axis& a, bool periodic, double lo, double hi, const char* name) {
    a.periodic = periodic;
    if (!periodic) return;
    const double length = hi - lo;
    if (!(std::isfinite(length) && length > 0.0)) {
      throw InputError(std::string("CellList: periodic axis ") + name + " needs max > min, got length " +
                       std::to_string(length));
    }
    a.origin = lo;
    a.length = length;
    a.quarter_length = 0.25 * length;
    a.count = cells_for(length, cell_size, true);
    a.width = length / static_cast<double>(a.count);
    a.inv_width = 1.0 / a.width;
    a.scale = std::max(std::abs(lo), std::abs(hi));
  };
  setup(x_, domain.periodic_x, domain.min.x(), domain.max.x(), "x");
  setup(y_, domain.periodic_y, domain.min.y(), domain.max.y(), "y");
}

void CellList::build(std::span<const Vec2> points) {
  const std::size_t n = points.size();
  if (n > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
    throw InputError("CellList::build: " + std::to_string(n) + " points, at most INT32_MAX supported");
  }

  Vec2 lo = Vec2::Zero(), hi = Vec2::Zero();
  if (n > 0) lo = hi = points[0];
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2& p = points[i];
    if (!(std::isfinite(p.x()) && std::isfinite(p.y()))) {
      throw InputError("CellList::build: point " + std::to_string(i) + " has a non-finite coordinate (" +
                       std::to_string(p.x()) + ", " + std::to_string(p.y()) + ")");
    }
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  x_.all_inside = n == 0 || (lo.x() >= domain_.min.x() && hi.x() < domain_.max.x());
  y_.all_inside = n == 0 || (lo.y() >= domain_.min.y() && hi.y() < domain_.max.y());

  auto layout = [&](Axis& a, double amin, double amax, double domain_lo, double domain_hi) {
    if (a.periodic) {
      a.count = cells_for(a.length, cell_size_, true);
      a.width = a.length / static_cast<double>(a.count);
      a.scale = std::max({std::abs(domain_lo), std::abs(domain_hi), std::abs(amin), std::abs(amax)});
    } else {
      a.origin = amin;
      a.length = amax - amin;
      a.width = cell_size_;
      a.count = cells_for(a.length, a.width, false);
      a.scale = std::max(std::abs(amin), std::abs(amax));
    }
    a.inv_width = 1.0 / a.width;
  };
  layout(x_, lo.x(), hi.x(), domain_.min.x(), domain_.max.x());
  layout(y_, lo.y(), hi.y(), domain_.min.y(), domain_.max.y());

  // Keep the grid O(N) in memory even for a few points far apart: coarsen both axes by 2 until it fits.
  const std::int64_t max_cells = 4 * static_cast<std::int64_t>(n) + 1024;
  auto coarsen = [](Axis& a) {
    if (a.periodic) {
      a.count = std::max<std::int64_t>(1, a.count / 2);
      a.width = a.length / static_cast<double>(a.count);
    } else {
      a.width *= 2.0;
      a.count = cells_for(a.length, a.width, false);
    }
    a.inv_width = 1.0 / a.width;
  };
  while (x_.count * y_.count > max_cells) {
    coarsen(x_);
    coarsen(y_);
  }

  // Counting sort by cell. Counts go to cell_start_[c], an inclusive scan turns them into cell ends, and
  // placing the points in decreasing index order moves each entry back to its cell start while leaving
  // the indices increasing within each cell.
  const std::int64_t n_cells = x_.count * y_.count;
  cell_start_.assign(static_cast<std::size_t>(n_cells) + 1, 0);
  point_cell_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2 w = domain_.wrap(points[i]);
    const std::int64_t c = y_.cell(w.y()) * x_.count + x_.cell(w.x());
    point_cell_[i] = c;
    ++cell_start_[static_cast<std::size_t>(c)];
  }
  for (std::int64_t c = 1; c <= n_cells; ++c) {
    cell_start_[static_cast<std::size_t>(c)] += cell_start_[static_cast<std::size_t>(c) - 1];
  }
  cell_points_.resize(n);
  cell_positions_.resize(n);
  for (std::size_t i = n; i-- > 0;) {
    const auto k = static_cast<std::size_t>(--cell_start_[static_cast<std::size_t>(point_cell_[i])]);
    cell_points_[k] = static_cast<std::int32_t>(i);
    cell_positions_[k] = points[i];
  }
}

CellList::Span1 CellList::cells_within(const Axis& a, double c, double radius) {
  const double margin =
      kMarginRelative * (a.scale + std::abs(c) + radius) + std::numeric_limits<double>::min();
  const double t_lo = std::floor((c - radius - margin - a.origin) * a.inv_width);
  const double t_hi = std::floor((c + radius + margin - a.origin) * a.inv_width);
  const auto count = static_cast<double>(a.count);
  if (a.periodic) {
    if (t_hi - t_lo + 1.0 >= count) return {0, a.count};
    // Here t_lo and t_hi are within a few cells of [0, count): c is wrapped and radius < period.
    const auto lo = static_cast<std::int64_t>(t_lo);
    const auto hi = static_cast<std::int64_t>(t_hi);
    std::int64_t first = lo;  // in [-count - 1, count] here
    while (first < 0) first += a.count;
    while (first >= a.count) first -= a.count;
    return {first, hi - lo + 1};
  }
  if (t_hi < 0.0 || t_lo > count - 1.0) return {0, 0};
  const auto lo = static_cast<std::int64_t>(std::max(t_lo, 0.0));
  const auto hi = static_cast<std::int64_t>(std::min(t_hi, count - 1.0));
  return {lo, hi - lo + 1};
}

void CellList::query(const Vec2& x, double radius, std::int32_t skip, std::vector<std::int32_t>& out) const {
  if (!(std::isfinite(x.x()) && std::isfinite(x.y()))) {
    throw InputError("CellList::query: non-finite query point (" + std::to_string(x.x()) + ", " +
                     std::to_string(x.y()) + ")");
  }
  if (!(std::isfinite(radius) && radius >= 0.0)) {
    throw InputError("CellList::query: radius must be finite and >= 0, got " + std::to_string(radius));
  }
  query_unchecked(x, radius, skip, out);
}

CellList::Image CellList::image_of_run(const Axis& a, std::int64_t c_begin, std::int64_t c_end, double c,
                                       bool c_inside) {
  // Domain::delta subtracts L * round(d / L) on a periodic axis. When the query coordinate and every
  // point lie in [min, max), the points of cells [c_begin, c_end) have d = p - c within
  // [dlo, dhi] (up to round-off far below L / 4). If that interval sits within m +- L/4 for one integer m,
  // round(d / L) is m for all of them and delta is exactly (p - c) - L * m: the same operations, so the
  // same bits. Otherwise (tiny periods, points outside the period) the caller calls delta itself.
  if (!a.periodic) return {true, 0.0};
  if (!(a.all_inside && c_inside)) return {false, 0.0};
  const double dlo = a.origin + static_cast<double>(c_begin) * a.width - c;
  const double dhi = a.origin + static_cast<double>(c_end) * a.width - c;
  const double mid = 0.5 * (dlo + dhi);
  const double m = mid > 0.5 * a.length ? 1.0 : (mid < -0.5 * a.length ? -1.0 : 0.0);  // |d| < L here
  const double shift = a.length * m;
  const bool exact = dlo - shift >= -a.quarter_length && dhi - shift <= a.quarter_length;
  return {exact, shift};
}

template <class Accept>
void CellList::visit(const Vec2& x, double radius, std::int32_t skip, Accept&& accept) const {
  const Vec2 xw = domain_.wrap(x);  // only the cell range uses the wrapped point; distances use x itself
  const Span1 sx = cells_within(x_, xw.x(), radius);
  const Span1 sy = cells_within(y_, xw.y(), radius);
  if (sx.count == 0 || sy.count == 0) return;
  const bool x_inside = x.x() == xw.x(), y_inside = x.y() == xw.y();

  // Cells cx_begin .. cx_end of one row are contiguous in cell_points_: one run of candidates. With a
  // known image shift the loop has no call in it and stays in registers; both loops decide the same.
  // accept(j, in) sees every candidate, so callers can stay branch-free: whether a candidate is in
  // depends on the jitter of the points and defeats branch prediction (a factor 2 in time).
  auto scan = [&](std::int64_t row, std::int64_t cx_begin, std::int64_t cx_end, const Image& iy) {
    const Image ix = image_of_run(x_, cx_begin, cx_end, x.x(), x_inside);
    const auto k_begin = static_cast<std::size_t>(cell_start_[static_cast<std::size_t>(row + cx_begin)]);
    const auto k_end = static_cast<std::size_t>(cell_start_[static_cast<std::size_t>(row + cx_end)]);
    if (ix.exact && iy.exact) {
      const Vec2 shift(ix.shift, iy.shift);
      for (std::size_t k = k_begin; k < k_end; ++k) {
        const std::int32_t j = cell_points_[k];
        accept(j, (j != skip) & within_radius((cell_positions_[k] - x) - shift, radius));
      }
    } else {
      for (std::size_t k = k_begin; k < k_end; ++k) {
        const std::int32_t j = cell_points_[k];
        accept(j, (j != skip) & within_radius(domain_.delta(x, cell_positions_[k]), radius));
      }
    }
  };
  for (std::int64_t ky = 0; ky < sy.count; ++ky) {
    std::int64_t cy = sy.first + ky;
    if (cy >= y_.count) cy -= y_.count;
    const Image iy = image_of_run(y_, cy, cy + 1, x.y(), y_inside);
    const std::int64_t row = cy * x_.count;
    const std::int64_t end = sx.first + sx.count;
    scan(row, sx.first, std::min(end, x_.count), iy);
    if (end > x_.count) scan(row, 0, end - x_.count, iy);  // the run that wraps around the period
  }
}

void CellList::query_unchecked(const Vec2& x, double radius, std::int32_t skip,
                               std::vector<std::int32_t>& out) const {
  const std::size_t first_out = out.size();
  visit(x, radius, skip, [&out](std::int32_t j, bool in) {
    if (in) out.push_back(j);
  });
  std::sort(out.begin() + static_cast<std::ptrdiff_t>(first_out), out.end());
}

namespace {

// Insertion sort: the lists are short (about 20 for the MLS support) and arrive as a few increasing
// runs (cells hold increasing indices), so it does about n comparisons where std::sort partitions first.
void sort_short_list(std::int32_t* first, std::int32_t* last) {
  for (std::int32_t* p = first + 1; p < last; ++p) {
    const std::int32_t v = *p;
    std::int32_t* q = p;
    for (; q > first && q[-1] > v; --q) *q = q[-1];
    *q = v;
  }
}

void check_radius(double radius) {
  if (!(std::isfinite(radius) && radius > 0.0)) {
    throw InputError("find_neighbours: radius must be finite and > 0, got " + std::to_string(radius));
  }
}

}  // namespace

NeighbourList find_neighbours(std::span<const Vec2> points, const Domain& domain, double radius) {
  NeighbourList out;
  find_neighbours(points, domain, radius, out);
  return out;
}

void find_neighbours(std::span<const Vec2> points, const Domain& domain, double radius, NeighbourList& out) {
  check_radius(radius);
  CellList cells(domain, radius);
  cells.build(points);
  find_neighbours(cells, points, radius, out);
}

void find_neighbours(const CellList& cells, std::span<const Vec2> points, double radius, NeighbourList& out) {
  check_radius(radius);
  if (cells.point_count() != points.size()) {
    throw InputError("find_neighbours: the cell list holds " + std::to_string(cells.point_count()) +
                     " points, " + std::to_string(points.size()) + " given");
  }
  const auto n = static_cast<std::int64_t>(points.size());
  out.offsets.resize(static_cast<std::size_t>(n) + 1);
  out.offsets[0] = 0;

  // One pass over the particles in fixed blocks (an OpenMP loop with independent iterations): each
  // block gathers its particles' lists, each sorted, into a buffer of its own and counts them;
  // the counts become offsets, and the blocks are copied into place in parallel. Each list depends
  // only on the points, so the result is the same for any thread count (and the same as the two
  // passes of count and fill this replaced, which visited every candidate twice).
  constexpr std::int64_t kBlock = 512;
  const std::int64_t blocks = (n + kBlock - 1) / kBlock;
  std::int64_t* const offsets = out.offsets.data();
  std::vector<std::vector<std::int32_t>> block_lists(static_cast<std::size_t>(blocks));
#pragma omp parallel for schedule(dynamic, 1)
  for (std::int64_t b = 0; b < blocks; ++b) {
    std::vector<std::int32_t>& list = block_lists[static_cast<std::size_t>(b)];
    std::size_t used = 0;  // the block's entries so far (the buffer grows ahead of them)
    for (std::int64_t i = b * kBlock, stop = std::min(n, i + kBlock); i < stop; ++i) {
      const std::size_t first = used;
      // Branch-free fill: every candidate is written at the next free slot and kept only if it is
      // in (whether it is depends on the jitter of the points and defeats branch prediction).
      cells.visit(points[static_cast<std::size_t>(i)], radius, static_cast<std::int32_t>(i),
                  [&list, &used](std::int32_t j, bool in) {
                    if (used == list.size()) list.resize(2 * list.size() + 1024);
                    list[used] = j;
                    used += in;
                  });
      sort_short_list(list.data() + first, list.data() + used);
      offsets[i + 1] = static_cast<std::int64_t>(used - first);
    }
    list.resize(used);
  }
  for (std::int64_t i = 0; i < n; ++i) offsets[i + 1] += offsets[i];
  out.indices.resize(static_cast<std::size_t>(offsets[n]));
  std::int32_t* const indices = out.indices.data();
#pragma omp parallel for schedule(static)
  for (std::int64_t b = 0; b < blocks; ++b) {
    const std::vector<std::int32_t>& list = block_lists[static_cast<std::size_t>(b)];
    std::copy(list.begin(), list.end(), indices + offsets[b * kBlock]);
  }
}

bool narrow_neighbours(const NeighbourList& wide, double wide_radius, std::span<const Vec2> before,
                       std::span<const Vec2> points, const Domain& domain, double radius,
                       NeighbourList& out) {
  check_radius(radius);
  const auto n = static_cast<std::int64_t>(points.size());
  if (wide.size() != points.size() || before.size() != points.size() || !(radius < wide_radius)) return false;
  double moved2 = 0.0;  // the largest squared displacement
#pragma omp parallel for schedule(static) reduction(max : moved2)
  for (std::int64_t i = 0; i < n; ++i) {
    moved2 = std::max(
        moved2,
        domain.delta(before[static_cast<std::size_t>(i)], points[static_cast<std::size_t>(i)]).squaredNorm());
  }
  // |d_now| <= radius implies |d_before| <= radius + 2 max |displacement| (triangle inequality).
  if (!(radius + 2.0 * std::sqrt(moved2) <= wide_radius * (1.0 - 1e-9))) return false;
  const auto in = [&](std::int64_t i, std::int32_t j) {
    return within_radius(
        domain.delta(points[static_cast<std::size_t>(i)], points[static_cast<std::size_t>(j)]), radius);
  };
  // One distance test per pair: each list is filtered into the place of its wide list (in
  // parallel), then the lists are moved together in order.
  out.offsets.resize(static_cast<std::size_t>(n) + 1);
  out.offsets[0] = 0;
  out.indices.resize(wide.indices.size());
  std::int64_t* const offsets = out.offsets.data();
  std::int32_t* const indices = out.indices.data();
#pragma omp parallel for schedule(dynamic, 512)
  for (std::int64_t i = 0; i < n; ++i) {
    std::int32_t* const first = indices + wide.offsets[static_cast<std::size_t>(i)];
    std::int32_t* last = first;
    for (const std::int32_t j : wide.of(static_cast<std::size_t>(i))) {  // sorted, so is the result
      if (in(i, j)) *last++ = j;
    }
    offsets[i + 1] = last - first;
  }
  for (std::int64_t i = 0; i < n; ++i) {
    const std::int64_t from = wide.offsets[static_cast<std::size_t>(i)];
    // offsets[i] <= from: the move goes left, so a forward copy is safe (or nowhere: none).
    if (offsets[i] < from) std::copy(indices + from, indices + from + offsets[i + 1], indices + offsets[i]);
    offsets[i + 1] += offsets[i];
  }
  out.indices.resize(static_cast<std::size_t>(offsets[n]));
  return true;
}

}  // namespace mlpgr
