#pragma once
/// JSON Schema validation with valijson, kept in its own translation unit: valijson is heavy to
/// compile, and its inlined std::string code trips GCC 12's -Wrestrict false positive (GCC PR 105329),
/// which runner/CMakeLists.txt silences for this file only.
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace mlpgr::runner {

/// One valijson error: the path of the failing value (object keys and array indices, root first) and
/// valijson's description of what failed.
struct RawSchemaError {
  std::vector<std::string> path;
  std::string description;
};

/// Validates `document` against the draft-7 `schema`, collecting every error valijson reports.
/// The schema is parsed into valijson's form once, on the first call; later calls must pass the same
/// schema object. Throws std::runtime_error if the schema itself cannot be parsed.
[[nodiscard]] std::vector<RawSchemaError> validate_with_schema(const nlohmann::json& schema,
                                                               const nlohmann::json& document);

}  // namespace mlpgr::runner
