#define VALIJSON_USE_EXCEPTIONS 1

#include "schema_validation.hpp"

#include <memory>
#include <nlohmann/json.hpp>
#include <valijson/adapters/nlohmann_json_adapter.hpp>
#include <valijson/schema.hpp>
#include <valijson/schema_parser.hpp>
#include <valijson/validator.hpp>

namespace mlpgr::runner {

std::vector<RawSchemaError> validate_with_schema(const nlohmann::json& schema,
                                                 const nlohmann::json& document) {
  // Function-local static: thread-safe one-time parse; valijson::Schema is neither copyable nor movable.
  static const std::unique_ptr<valijson::Schema> parsed = [&schema] {
    auto s = std::make_unique<valijson::Schema>();
    valijson::SchemaParser parser(valijson::SchemaParser::kDraft7);
    valijson::adapters::NlohmannJsonAdapter adapter(schema);
    parser.populateSchema(adapter, *s);
    return s;
  }();
  valijson::ValidationResults results;
  valijson::Validator validator(valijson::Validator::kStrongTypes);  // one per call: it caches regexes
  valijson::adapters::NlohmannJsonAdapter adapter(document);
  validator.validate(*parsed, adapter, &results);
  std::vector<RawSchemaError> errors;
  valijson::ValidationResults::Error error;
  while (results.popError(error)) {
    RawSchemaError raw;
    raw.description = error.description;
    for (std::size_t i = 1; i < error.context.size();
         ++i) {  // context[0] is "<root>"; then "[key]" or "[index]"
      const std::string& c = error.context[i];
      raw.path.push_back(c.size() >= 2 && c.front() == '[' && c.back() == ']' ? c.substr(1, c.size() - 2)
                                                                              : c);
    }
    errors.push_back(std::move(raw));
  }
  return errors;
}

}  // namespace mlpgr::runner
