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
}

}  // namespace mlpgr
