#pragma once
/// Typed exceptions of the engine. The engine never exits; only the two main()s map these to exit codes
/// (InputError -> 2, NumericalError -> 3, see ../shared/spec/interfaces.md §2).
#include <stdexcept>
#include <string>

namespace mlpgr {

/// Bad input handed to the engine (inconsistent options, an empty particle set, ...).
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The simulation failed numerically: NaN/Inf, a particle left the domain, a linear solve failed.
/// The message names the step, the time and what went wrong.
class NumericalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace mlpgr
