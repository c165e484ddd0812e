#include "mlpgr/state.hpp"

#include <string>

#include "mlpgr/errors.hpp"

namespace mlpgr {

void State::check_consistent() const {
  particles.check_consistent();
  const std::size_t n = particles.size();
  auto check = [n](std::size_t m, const char* name) {
    if (m != n) {
      throw InputError(std::string("State: ") + name + " has " + std::to_string(m) + " entries for " +
                       std::to_string(n) + " particles");
    }
  };
  check(acceleration.size(), "acceleration");
  check(nodal_pressure.size(), "nodal_pressure");
  check(nodal_pressure_other.size(), "nodal_pressure_other");
  if (!nodal_pressure_previous.empty()) check(nodal_pressure_previous.size(), "nodal_pressure_previous");
  if (!pressure_acceleration.empty()) check(pressure_acceleration.size(), "pressure_acceleration");
  const PreconditionerSource& pc = preconditioner;
  if (!pc.empty()) {
    const auto rows = static_cast<std::size_t>(pc.matrix.rows());
    if (pc.matrix.cols() != pc.matrix.rows() || pc.layout.size() >= rows || pc.step < 0 || pc.step > step) {
      throw InputError("State: the preconditioner source is inconsistent (" + std::to_string(pc.matrix.rows()) + " x " +
                       std::to_string(pc.matrix.cols()) + " matrix, " + std::to_string(pc.layout.size()) +
                       " unknowns in its layout, built at step " + std::to_string(pc.step) + " of " +
                       std::to_string(step) + ")");
    }
  }
}

}  // namespace mlpgr
