#pragma once
// Test quadratics shared by the MLS and least-squares stencil tests: f = c0 + c1 x + c2 y + c3 x^2
// + c4 xy + c5 y^2 with its exact gradient and Laplacian.
#include "mlpgr/geometry.hpp"

namespace mlpgr::testing {

struct Quadratic {
  double c[6];
  [[nodiscard]] double value(const Vec2& p) const {
    const double x = p.x(), y = p.y();
    return c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * x * y + c[5] * y * y;
  }
  [[nodiscard]] Vec2 gradient(const Vec2& p) const {
    return {c[1] + 2.0 * c[3] * p.x() + c[4] * p.y(), c[2] + c[4] * p.x() + 2.0 * c[5] * p.y()};
  }
  [[nodiscard]] double laplacian() const { return 2.0 * (c[3] + c[5]); }
};

inline constexpr Quadratic kQuadratics[] = {
    {{1.3, -0.7, 2.1, 0.9, -1.7, 0.4}},
    {{-2.0, 0.3, -1.1, -0.6, 0.8, 1.9}},
    {{0.1, 4.0, 0.5, 2.5, 0.0, -3.2}},
};

}  // namespace mlpgr::testing
