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
    // The layout is of the system it serves now: the remap matrix's when it was remapped.
    const bool remapped = pc.remap_step >= 0;
    const auto serving = static_cast<std::size_t>(remapped ? pc.remap_matrix.rows() : pc.matrix.rows());
    if (pc.matrix.cols() != pc.matrix.rows() || pc.layout.size() >= serving || pc.step < 0 ||
        pc.step > step) {
      throw InputError(
          "State: the preconditioner source is inconsistent (" + std::to_string(pc.matrix.rows()) + " x " +
          std::to_string(pc.matrix.cols()) + " matrix" +
          (remapped ? ", remapped onto " + std::to_string(serving) + " unknowns" : std::string()) + ", " +
          std::to_string(pc.layout.size()) + " unknowns in its layout, built at step " +
          std::to_string(pc.step) + " of " + std::to_string(step) + ")");
    }
    if (pc.build_phase.size() != pc.build_position.size() || pc.build_phase.size() >= rows) {
      throw InputError("State: the preconditioner source's build phases (" +
                       std::to_string(pc.build_phase.size()) + ") and positions (" +
                       std::to_string(pc.build_position.size()) + ") do not match its " +
                       std::to_string(rows) + " x " + std::to_string(rows) + " matrix");
    }
    if (remapped && (pc.remap_matrix.cols() != pc.remap_matrix.rows() || pc.remap_origin.size() != serving ||
                     pc.remap_step < pc.step || pc.remap_step > step)) {
      throw InputError("State: the preconditioner source's remap is inconsistent (" +
                       std::to_string(serving) + " x " + std::to_string(pc.remap_matrix.cols()) +
                       " matrix, " + std::to_string(pc.remap_origin.size()) + " origins, remapped at step " +
                       std::to_string(pc.remap_step) + " of " + std::to_string(step) + ")");
    }
  }
}

}  // namespace mlpgr
