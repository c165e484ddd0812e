#pragma once
/// The rectangular domain with optional periodicity, and the minimum-image displacement that every
/// kernel uses so that periodic neighbours are real neighbours, never ghost copies.
#include <Eigen/Core>
#include <cmath>

namespace mlpgr {

using Vec2 = Eigen::Vector2d;

struct Domain {
  Vec2 min{0.0, 0.0};
  Vec2 max{1.0, 1.0};
  bool periodic_x = false;
  bool periodic_y = false;

  [[nodiscard]] Vec2 length() const { return max - min; }

  /// Displacement to - from, wrapped to the nearest periodic image on periodic axes.
  [[nodiscard]] Vec2 delta(const Vec2& from, const Vec2& to) const {
    Vec2 d = to - from;
    if (periodic_x) {
      const double l = max.x() - min.x();
      d.x() -= l * std::round(d.x() / l);
    }
    if (periodic_y) {
      const double l = max.y() - min.y();
      d.y() -= l * std::round(d.y() / l);
    }
    return d;
  }

  /// Maps a position back into [min, max) on periodic axes; other axes are left alone.
  [[nodiscard]] Vec2 wrap(Vec2 p) const {
    if (periodic_x) {
      const double l = max.x() - min.x();
      p.x() -= l * std::floor((p.x() - min.x()) / l);
      if (p.x() >= max.x()) p.x() = min.x();
    }
    if (periodic_y) {
      const double l = max.y() - min.y();
      p.y() -= l * std::floor((p.y() - min.y()) / l);
      if (p.y() >= max.y()) p.y() = min.y();
    }
    return p;
  }
};

}  // namespace mlpgr
