// The case manifest: parse, override, validate (schema + physics), resolve, hash, convert, sweep.
// Contract: ../shared/spec/interfaces.md §1.1 and §3; messages follow ../shared/style.md convention 5.
#include "manifest.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <tuple>

#include "schema_validation.hpp"

namespace mlpgr::runner {

namespace {

using json = nlohmann::json;

// ---------------------------------------------------------------------------------------------
// Small text helpers

std::string escape_segment(std::string_view s) {
  std::string out;
  for (char c : s) {
    if (c == '~') {
      out += "~0";
    } else if (c == '/') {
      out += "~1";
    } else {
      out += c;
    }
  }
  return out;
}

std::string pointer_of(const std::vector<std::string>& segments, std::size_t count = std::string::npos) {
  std::string out;
  count = std::min(count, segments.size());
  for (std::size_t i = 0; i < count; ++i) {
    out += '/';  // appended piecewise: "/" + string trips GCC 12's -Wrestrict false positive (PR 105329)
    out += escape_segment(segments[i]);
  }
  return out;
}

std::string quote_json(std::string_view s) { return json(std::string(s)).dump(); }

// A value as the user wrote it, shortened for a one-line message.
std::string shown(const json& v) {
  std::string s = v.dump();
  if (s.size() > 80) s = s.substr(0, 77) + "...";
  return s;
}

std::string num(double v) {
  std::ostringstream out;
  out.precision(10);
  out << v;
  return out.str();
}

std::string join(const std::vector<std::string>& items, std::string_view sep) {
  std::string out;
  for (std::size_t i = 0; i < items.size(); ++i) {
    if (i > 0) out += sep;
    out += items[i];
  }
  return out;
}

std::vector<std::string> split(std::string_view s, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t end = s.find(sep, start);
    out.emplace_back(s.substr(start, end == std::string_view::npos ? std::string_view::npos : end - start));
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
  return out;
}

// Optimal string alignment distance (Levenshtein with transpositions), for "did you mean".
std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::vector<std::size_t>> d(a.size() + 1, std::vector<std::size_t>(b.size() + 1));
  for (std::size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  }
  return d[a.size()][b.size()];
}

std::string did_you_mean(std::string_view got, const std::vector<std::string>& candidates) {
  std::string best;
  std::size_t best_d = std::numeric_limits<std::size_t>::max();
  for (const std::string& c : candidates) {
    const std::size_t d = edit_distance(got, c);
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  if (best.empty() || best_d > 2 || best_d >= best.size()) return "";
  return "; did you mean " + quote_json(best) + "?";
}

// ---------------------------------------------------------------------------------------------
// The embedded schema, parsed once (function-local statics: thread-safe initialisation).

const json& schema_json() {
  static const json schema = json::parse(case_schema());
  return schema;
}

const json* resolve_ref(const json* node) {
  for (int guard = 0; node && node->is_object() && guard < 16; ++guard) {
    const auto it = node->find("$ref");
    if (it == node->end() || !it->is_string()) return node;
    const std::string ref = it->get<std::string>();
    if (ref.empty() || ref[0] != '#') return nullptr;
    const json::json_pointer p(ref.substr(1));
    if (!schema_json().contains(p)) return nullptr;
    node = &schema_json().at(p);
  }
  return node;
}

// A schema node with its $ref resolved, plus the members of its allOf: all constraints that apply.
void expand(const json* node, std::vector<const json*>& out) {
  node = resolve_ref(node);
  if (!node || !node->is_object()) return;
  out.push_back(node);
  const auto it = node->find("allOf");
  if (it != node->end() && it->is_array()) {
    for (const json& member : *it) expand(&member, out);
  }
}

const json* child_schema(const json& s, const std::string& segment) {
  if (const auto p = s.find("properties"); p != s.end() && p->is_object()) {
    if (const auto c = p->find(segment); c != p->end()) return &*c;
  }
  if (const auto pp = s.find("patternProperties"); pp != s.end() && pp->is_object()) {
    for (const auto& [pattern, sub] : pp->items()) {
      if (std::regex_search(segment, std::regex(pattern))) return &sub;
    }
  }
  if (const auto ap = s.find("additionalProperties"); ap != s.end() && ap->is_object()) return &*ap;
  if (const auto it = s.find("items"); it != s.end() && it->is_object()) return &*it;
  return nullptr;
}

std::vector<const json*> schemas_at(const std::vector<std::string>& segments) {
  std::vector<const json*> current;
  expand(&schema_json(), current);
  for (const std::string& seg : segments) {
    std::vector<const json*> next;
    for (const json* s : current) {
      if (const json* c = child_schema(*s, seg)) expand(c, next);
    }
    current = std::move(next);
  }
  return current;
}

const json* keyword(const std::vector<const json*>& nodes, const char* name) {
  for (const json* n : nodes) {
    if (const auto it = n->find(name); it != n->end()) return &*it;
  }
  return nullptr;
}

std::string keyword_string(const std::vector<const json*>& nodes, const char* name, std::string fallback) {
  const json* k = keyword(nodes, name);
  return k && k->is_string() ? k->get<std::string>() : fallback;
}

std::vector<std::string> property_names(const std::vector<const json*>& nodes) {
  std::vector<std::string> names;
  for (const json* n : nodes) {
    if (const auto p = n->find("properties"); p != n->end() && p->is_object()) {
      for (const auto& [k, v] : p->items()) names.push_back(k);
    }
  }
  return names;
}

bool key_allowed(const std::vector<const json*>& nodes, const std::string& key) {
  for (const json* n : nodes) {
    if (const auto p = n->find("properties"); p != n->end() && p->is_object() && p->contains(key))
      return true;
    if (const auto pp = n->find("patternProperties"); pp != n->end() && pp->is_object()) {
      for (const auto& [pattern, sub] : pp->items()) {
        if (std::regex_search(key, std::regex(pattern))) return true;
      }
    }
    if (const auto ap = n->find("additionalProperties"); ap != n->end() && (ap->is_object() || *ap == true))
      return true;
  }
  return false;
}

const json* instance_at(const json& doc, const std::vector<std::string>& segments) {
  const json* node = &doc;
  for (const std::string& seg : segments) {
    if (node->is_object()) {
      const auto it = node->find(seg);
      if (it == node->end()) return nullptr;
      node = &*it;
    } else if (node->is_array()) {
      char* end = nullptr;
      const unsigned long long i = std::strtoull(seg.c_str(), &end, 10);
      if (seg.empty() || *end != '\0' || i >= node->size()) return nullptr;
      node = &(*node)[static_cast<std::size_t>(i)];
    } else {
      return nullptr;
    }
  }
  return node;
}

// ---------------------------------------------------------------------------------------------
// Schema errors: valijson reports generic descriptions with a context path; these are turned into
// "what was expected, got what" from the schema node and the value at that path.

std::string expected_type_text(const std::vector<const json*>& nodes) {
  const json* type = keyword(nodes, "type");
  const json* min_items = keyword(nodes, "minItems");
  const json* max_items = keyword(nodes, "maxItems");
  auto one = [](const std::string& t) -> std::string {
    if (t == "number") return "a number";
    if (t == "integer") return "an integer";
    if (t == "string") return "a string";
    if (t == "object") return "an object";
    if (t == "array") return "an array";
    if (t == "boolean") return "true or false";
    if (t == "null") return "null";
    return t;
  };
  if (type && type->is_string()) {
    const std::string t = type->get<std::string>();
    if (t == "array" && min_items && max_items && *min_items == 2 && *max_items == 2)
      return "a 2-vector [x, y]";
    if (t == "object") {
      const auto names = property_names(nodes);
      if (!names.empty() && names.size() <= 12) return "an object {" + join(names, ", ") + "}";
    }
    return one(t);
  }
  if (type && type->is_array()) {
    std::vector<std::string> parts;
    for (const json& t : *type) parts.push_back(one(t.get<std::string>()));
    return join(parts, " or ");
  }
  return "another type";
}

std::string range_text(const std::vector<const json*>& nodes) {
  const json* xmin = keyword(nodes, "exclusiveMinimum");
  const json* imin = keyword(nodes, "minimum");
  const json* xmax = keyword(nodes, "exclusiveMaximum");
  const json* imax = keyword(nodes, "maximum");
  const json* lo = xmin ? xmin : imin;
  const json* hi = xmax ? xmax : imax;
  if (lo && hi) {
    return "must be in " + std::string(xmin ? "(" : "[") + lo->dump() + ", " + hi->dump() +
           (xmax ? ")" : "]");
  }
  if (lo) return std::string("must be ") + (xmin ? "> " : ">= ") + lo->dump();
  if (hi) return std::string("must be ") + (xmax ? "< " : "<= ") + hi->dump();
  return "out of range";
}

std::string noun_of(const std::vector<const json*>& nodes) {
  return keyword_string(nodes, "x-key-noun", "key");
}

bool starts_with(std::string_view s, std::string_view prefix) { return s.substr(0, prefix.size()) == prefix; }

std::string quoted_part(const std::string& description) {
  const std::size_t a = description.find('\'');
  const std::size_t b = description.rfind('\'');
  return a != std::string::npos && b > a ? description.substr(a + 1, b - a - 1) : "";
}

// oneOf branches that are just {"required": [...]}: the keys of an "exactly one of" rule.
std::vector<std::string> one_of_keys(const std::vector<const json*>& nodes) {
  std::vector<std::string> keys;
  const json* one_of = keyword(nodes, "oneOf");
  if (!one_of || !one_of->is_array()) return keys;
  for (const json& branch : *one_of) {
    const auto r = branch.find("required");
    if (r == branch.end() || !r->is_array()) continue;
    for (const json& k : *r) keys.push_back(k.get<std::string>());
  }
  return keys;
}

void translate(const std::vector<std::string>& segments, const std::string& description, const json& doc,
               std::vector<ManifestIssue>& out) {
  static constexpr std::string_view cascades[] = {
      "Failed to validate against schema associated with property name",
      "Failed to validate item #",
      "Failed to validate against additional properties schema",
      "Failed to validate against schema associated with pattern",
      "Failed to validate against child schema #",
  };
  for (std::string_view c : cascades) {
    if (starts_with(description, c)) return;  // the specific error at the child path says it better
  }
  const std::string where = pointer_of(segments);
  const auto nodes = schemas_at(segments);
  const json* value = instance_at(doc, segments);
  const std::string got = value ? shown(*value) : "nothing";

  if (starts_with(description, "Missing required property")) {
    const std::string key = quoted_part(description);
    const json* required = keyword(nodes, "required");
    const bool own = required && required->is_array() &&
                     std::find(required->begin(), required->end(), key) != required->end();
    const auto alternatives = one_of_keys(nodes);
    if (!own && std::find(alternatives.begin(), alternatives.end(), key) != alternatives.end()) return;
    out.push_back({where, "missing required key " + quote_json(key)});
    return;
  }
  if (starts_with(description, "Object contains a property that could not be validated")) {
    // valijson names only the first unknown key; report every one.
    const std::string noun = noun_of(nodes);
    const std::string rule = keyword_string(nodes, "x-key-rule", "");
    const auto names = property_names(nodes);
    if (value && value->is_object()) {
      for (const auto& [key, v] : value->items()) {
        if (key_allowed(nodes, key)) continue;
        if (names.empty()) {
          out.push_back({where, noun + " " + quote_json(key) + " is not valid (expected " +
                                    (rule.empty() ? "another name" : rule) + ")"});
        } else {
          out.push_back({where, "unknown " + noun + " " + quote_json(key) + " (" + join(names, ", ") + ")" +
                                    did_you_mean(key, names)});
        }
      }
    }
    return;
  }
  if (starts_with(description, "Value type not permitted")) {
    out.push_back({where, "expected " + expected_type_text(nodes) + ", got " + got});
    return;
  }
  if (starts_with(description, "Failed to match against any enum values")) {
    std::vector<std::string> options, plain;
    if (const json* e = keyword(nodes, "enum"); e && e->is_array()) {
      for (const json& o : *e) {
        options.push_back(o.dump());
        if (o.is_string()) plain.push_back(o.get<std::string>());
      }
    }
    const std::string hint =
        value && value->is_string() ? did_you_mean(value->get<std::string>(), plain) : "";
    out.push_back({where, "expected one of " + join(options, ", ") + ", got " + got + hint});
    return;
  }
  if (starts_with(description, "Failed to match expected value set by 'const'")) {
    const json* c = keyword(nodes, "const");
    out.push_back({where, "expected " + (c ? c->dump() : std::string("another value")) + ", got " + got});
    return;
  }
  if (starts_with(description, "Expected number")) {
    out.push_back({where, range_text(nodes) + ", got " + got});
    return;
  }
  if (starts_with(description, "Array should contain")) {
    const json* lo = keyword(nodes, "minItems");
    const json* hi = keyword(nodes, "maxItems");
    std::string expected;
    if (lo && hi && *lo == 2 && *hi == 2) {
      expected = "a 2-vector [x, y]";
    } else if (lo && starts_with(description, "Array should contain no fewer")) {
      expected = "at least " + lo->dump() + " item(s)";
    } else if (hi) {
      expected = "at most " + hi->dump() + " item(s)";
    } else {
      expected = "another number of items";
    }
    out.push_back({where, "expected " + expected + ", got " + got});
    return;
  }
  if (starts_with(description, "Object should have")) {
    const json* lo = keyword(nodes, "minProperties");
    const json* hi = keyword(nodes, "maxProperties");
    const std::string noun = noun_of(nodes);
    std::vector<std::string> present;
    if (value && value->is_object()) {
      for (const auto& [k, v] : value->items()) present.push_back(k);
    }
    const std::string found =
        present.empty() ? "none" : std::to_string(present.size()) + ": " + join(present, ", ");
    std::string expected;
    if (lo && hi && *lo == 1 && *hi == 1) {
      expected = "exactly one " + noun + " (" + join(property_names(nodes), ", ") + ")";
    } else if (lo && starts_with(description, "Object should have no fewer")) {
      expected = "at least " + lo->dump() + " " + noun + "(s)";
    } else {
      expected = "at most " + (hi ? hi->dump() : std::string("fewer")) + " " + noun + "(s)";
    }
    out.push_back({where, "expected " + expected + ", got " + found});
    return;
  }
  if (starts_with(description, "String should be")) {
    const json* hi = keyword(nodes, "maxLength");
    const json* lo = keyword(nodes, "minLength");
    const std::string expected = starts_with(description, "String should be no more") && hi
                                     ? "at most " + hi->dump() + " characters"
                                     : "at least " + (lo ? lo->dump() : std::string("more")) + " characters";
    out.push_back({where, "expected " + expected + ", got " + got});
    return;
  }
  if (starts_with(description, "Failed to match regex")) {
    const json* p = keyword(nodes, "pattern");
    out.push_back({where, "expected a string matching " +
                              (p ? p->get<std::string>() : std::string("the pattern")) + ", got " + got});
    return;
  }
  if (starts_with(description, "Failed to validate against any child schemas allowed by oneOf") ||
      starts_with(description, "Failed to validate against exactly one child schema")) {
    const auto keys = one_of_keys(nodes);
    if (!keys.empty()) {
      std::vector<std::string> q;
      for (const auto& k : keys) q.push_back(quote_json(k));
      std::vector<std::string> present;
      if (value && value->is_object()) {
        for (const auto& k : keys) {
          if (value->contains(k)) present.push_back(quote_json(k));
        }
      }
      out.push_back(
          {where, "expected exactly one of " + join(q, " or ") + ", got " +
                      (present.empty() ? std::string("neither") : "both (" + join(present, " and ") + ")")});
      return;
    }
  }
  out.push_back({where, description + " (got " + got + ")"});
}

// valijson checks "propertyNames" without reporting which key failed, so the names are checked here,
// walking the document along the schema.
void property_name_issues(const json& node, const std::vector<const json*>& schemas,
                          std::vector<std::string>& path, std::vector<ManifestIssue>& out) {
  if (node.is_object()) {
    for (const json* s : schemas) {
      const auto names = s->find("propertyNames");
      if (names == s->end() || !names->is_object() || !names->contains("pattern")) continue;
      const std::regex pattern((*names)["pattern"].get<std::string>());
      for (const auto& [key, child] : node.items()) {
        if (std::regex_search(key, pattern)) continue;
        const std::string rule =
            keyword_string(schemas, "x-key-rule", "a match of " + (*names)["pattern"].get<std::string>());
        out.push_back({pointer_of(path),
                       noun_of(schemas) + " " + quote_json(key) + " is not valid (expected " + rule + ")"});
      }
    }
  }
  if (!node.is_object() && !node.is_array()) return;
  std::size_t index = 0;
  for (auto it = node.begin(); it != node.end(); ++it, ++index) {
    path.push_back(node.is_object() ? it.key() : std::to_string(index));
    std::vector<const json*> sub;
    for (const json* s : schemas) {
      if (const json* c = child_schema(*s, path.back())) expand(c, sub);
    }
    if (!sub.empty()) property_name_issues(*it, sub, path, out);
    path.pop_back();
  }
}

// ---------------------------------------------------------------------------------------------
// Parsing with line/column and duplicate-key detection

struct Frame {
  bool is_object = true;
  std::set<std::string> keys;
  std::string key;
  std::size_t next_index = 0;
  std::size_t index = 0;
};

std::string line_column(std::string_view text, std::size_t byte) {
  // nlohmann's parse_error::byte is 1-based: the position of the last character read.
  const std::size_t pos = std::min(byte == 0 ? 0 : byte - 1, text.size());
  std::size_t line = 1, line_start = 0;
  for (std::size_t i = 0; i < pos; ++i) {
    if (text[i] == '\n') {
      ++line;
      line_start = i + 1;
    }
  }
  return "line " + std::to_string(line) + ", column " + std::to_string(pos - line_start + 1);
}

// Returns false (and records the issue) on a syntax error.
bool parse_collect(std::string_view text, json& out, std::vector<ManifestIssue>& issues) {
  std::vector<Frame> stack;
  auto element = [&stack]() {
    if (!stack.empty() && !stack.back().is_object) stack.back().index = stack.back().next_index++;
  };
  json::parser_callback_t callback = [&](int, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start:
        element();
        stack.push_back(Frame{event == json::parse_event_t::object_start, {}, {}, 0, 0});
        break;
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        if (!stack.empty()) stack.pop_back();
        break;
      case json::parse_event_t::key: {
        Frame& f = stack.back();
        const std::string k = parsed.get<std::string>();
        if (!f.keys.insert(k).second) {
          f.key.clear();
          std::string parent;
          for (std::size_t i = 0; i + 1 < stack.size(); ++i) {
            parent += '/';
            parent += stack[i].is_object ? escape_segment(stack[i].key) : std::to_string(stack[i].index);
          }
          issues.push_back(
              {parent, "duplicate key " + quote_json(k) + " (JSON keeps only one of them; give it once)"});
        }
        f.key = k;
        break;
      }
      case json::parse_event_t::value:
        element();
        break;
    }
    return true;
  };
  try {
    out = json::parse(text.begin(), text.end(), callback);
    return true;
  } catch (const json::parse_error& e) {
    std::string what = e.what();
    std::size_t at = what.find("column ");
    at = what.find(": ", at == std::string::npos ? 0 : at);
    if (at != std::string::npos) what = what.substr(at + 2);
    issues.push_back({line_column(text, e.byte), "invalid JSON: " + what});
    return false;
  } catch (const json::out_of_range&) {
    // A number beyond the range of a double (e.g. 1e309); nlohmann gives no position for it.
    issues.push_back({"", "invalid JSON: a number is too large to be represented (beyond 1.8e308)"});
    return false;
  }
}

// ---------------------------------------------------------------------------------------------
// Dotted paths

struct Assignment {
  std::string path;
  json value;
};

bool is_index(const std::string& s) {
  return !s.empty() && s.size() < 10 &&
         std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

std::string type_name(const json& v) {
  if (v.is_number()) return "a number";
  if (v.is_string()) return "a string";
  if (v.is_boolean()) return "a boolean";
  if (v.is_null()) return "null";
  return v.is_array() ? "an array" : "an object";
}

// Sets the value at a dotted path, creating missing objects (or copying missing arrays from `defaults`).
// Returns an issue instead of throwing.
std::optional<ManifestIssue> set_path(json& doc, const std::string& dotted, const json& value,
                                      const json* defaults) {
  const auto segments = split(dotted, '.');
  for (const auto& s : segments) {
    if (s.empty())
      return ManifestIssue{"",
                           "cannot set " + quote_json(dotted) +
                               ": expected a dotted path like \"particles.spacing\", got an empty segment"};
  }
  json* node = &doc;
  const json* ref = defaults;
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const std::string& seg = segments[i];
    const bool last = i + 1 == segments.size();
    const json* ref_child = nullptr;
    if (node->is_object()) {
      if (ref && ref->is_object() && ref->contains(seg)) ref_child = &(*ref)[seg];
      if (!last && !node->contains(seg)) {
        (*node)[seg] = ref_child && ref_child->is_array() ? *ref_child : json::object();
      }
      if (last) {
        (*node)[seg] = value;
        return std::nullopt;
      }
      node = &(*node)[seg];
    } else if (node->is_array()) {
      if (!is_index(seg) || std::stoul(seg) >= node->size()) {
        return ManifestIssue{pointer_of(segments, i),
                             "cannot set " + quote_json(dotted) + ": expected an array index in 0.." +
                                 std::to_string(static_cast<long>(node->size()) - 1) + ", got " +
                                 quote_json(seg)};
      }
      const std::size_t k = std::stoul(seg);
      if (ref && ref->is_array() && k < ref->size()) ref_child = &(*ref)[k];
      if (last) {
        (*node)[k] = value;
        return std::nullopt;
      }
      node = &(*node)[k];
    } else {
      return ManifestIssue{pointer_of(segments, i),
                           "cannot set " + quote_json(dotted) + ": expected an object or array at " +
                               (i == 0 ? std::string("the root") : pointer_of(segments, i)) + ", got " +
                               type_name(*node) + " " + shown(*node)};
    }
    ref = ref_child;
  }
  return std::nullopt;
}

// ---------------------------------------------------------------------------------------------
// Defaults, from the schema's "default" keywords; numbers at "type": "number" become doubles so
// that 1 and 1.0 give the same resolved case and hash.

void fill_defaults(json& node, const std::vector<const json*>& schemas) {
  if (node.is_number_integer() || node.is_number_unsigned()) {
    const json* type = keyword(schemas, "type");
    if (type && *type == "number") node = node.get<double>();
    return;
  }
  if (node.is_object()) {
    for (const json* s : schemas) {
      const auto props = s->find("properties");
      if (props == s->end() || !props->is_object()) continue;
      for (const auto& [key, sub] : props->items()) {
        if (node.contains(key)) continue;
        std::vector<const json*> sub_nodes;
        expand(&sub, sub_nodes);
        if (const json* d = keyword(sub_nodes, "default")) node[key] = *d;
      }
    }
    for (auto& [key, child] : node.items()) {
      std::vector<const json*> sub_nodes;
      for (const json* s : schemas) {
        if (const json* c = child_schema(*s, key)) expand(c, sub_nodes);
      }
      fill_defaults(child, sub_nodes);
    }
    return;
  }
  if (node.is_array()) {
    for (auto& child : node) {
      std::vector<const json*> sub_nodes;
      for (const json* s : schemas) {
        if (const auto it = s->find("items"); it != s->end() && it->is_object()) expand(&*it, sub_nodes);
      }
      fill_defaults(child, sub_nodes);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Tolerant accessors for the physics checks: they return nothing where the schema already complained.

const json* at(const json* node, std::string_view key) {
  if (!node || !node->is_object()) return nullptr;
  const auto it = node->find(key);
  return it == node->end() ? nullptr : &*it;
}
const json* at(const json* node, std::size_t index) {
  if (!node || !node->is_array() || index >= node->size()) return nullptr;
  return &(*node)[index];
}
std::optional<double> number(const json* node) {
  if (!node || !node->is_number()) return std::nullopt;
  return node->get<double>();
}
std::optional<Vec2> vec2(const json* node) {
  if (!node || !node->is_array() || node->size() != 2 || !(*node)[0].is_number() || !(*node)[1].is_number()) {
    return std::nullopt;
  }
  return Vec2((*node)[0].get<double>(), (*node)[1].get<double>());
}
std::optional<std::string> string(const json* node) {
  if (!node || !node->is_string()) return std::nullopt;
  return node->get<std::string>();
}

struct Box {
  Vec2 min, max;
};

// The bounding box of a region (sine_layer: x unbounded, y the band mean +- |amplitude|), and its
// smallest extent inside the domain (sine_layer: the thinnest part of the layer).
struct RegionShape {
  std::string type;
  std::optional<Box> bounds;
  std::optional<double> extent;
  std::string where_extent;  // pointer suffix to name for a degenerate region
};

RegionShape region_shape(const json* region, const std::optional<Box>& domain) {
  RegionShape shape;
  if (!region || !region->is_object() || region->size() != 1) return shape;
  shape.type = region->begin().key();
  const json* r = &region->begin().value();
  if (shape.type == "box") {
    const auto lo = vec2(at(r, "min"));
    const auto hi = vec2(at(r, "max"));
    if (lo && hi) {
      shape.bounds = Box{*lo, *hi};
      shape.extent = (*hi - *lo).minCoeff();
    }
  } else if (shape.type == "circle") {
    const auto c = vec2(at(r, "center"));
    const auto radius = number(at(r, "radius"));
    if (c && radius) {
      shape.bounds = Box{*c - Vec2::Constant(*radius), *c + Vec2::Constant(*radius)};
      shape.extent = 2.0 * *radius;
    }
  } else if (shape.type == "ellipse") {
    const auto c = vec2(at(r, "center"));
    const auto ab = vec2(at(r, "semi_axes"));
    if (c && ab) {
      shape.bounds = Box{*c - ab->cwiseAbs(), *c + ab->cwiseAbs()};
      shape.extent = 2.0 * ab->cwiseAbs().minCoeff();
    }
  } else if (shape.type == "polygon") {
    const json* pts = at(r, "points");
    if (pts && pts->is_array() && pts->size() >= 3) {
      Box b{Vec2::Constant(std::numeric_limits<double>::infinity()),
            Vec2::Constant(-std::numeric_limits<double>::infinity())};
      for (const json& p : *pts) {
        const auto v = vec2(&p);
        if (!v) return shape;
        b.min = b.min.cwiseMin(*v);
        b.max = b.max.cwiseMax(*v);
      }
      shape.bounds = b;
      shape.extent = (b.max - b.min).minCoeff();
    }
  } else if (shape.type == "sine_layer" && domain) {
    const auto mean = number(at(r, "mean"));
    const auto amplitude = number(at(r, "amplitude"));
    const auto side = string(at(r, "side"));
    if (mean && amplitude && side) {
      const double a = std::abs(*amplitude);
      shape.bounds = Box{Vec2(domain->min.x(), *mean - a), Vec2(domain->max.x(), *mean + a)};
      shape.extent = *side == "below" ? *mean - a - domain->min.y() : domain->max.y() - (*mean + a);
    }
  }
  return shape;
}

double polygon_area(const json& points) {
  double twice = 0.0;
  for (std::size_t i = 0, n = points.size(); i < n; ++i) {
    const json& a = points[i];
    const json& b = points[(i + 1) % n];
    twice += a[0].get<double>() * b[1].get<double>() - b[0].get<double>() * a[1].get<double>();
  }
  return 0.5 * twice;
}

// A spacing that divides both sides into whole numbers of intervals (>= 4 each), nearest to dx.
std::optional<std::array<double, 3>> nearest_valid_spacing(double lx, double ly, double dx) {
  std::optional<std::array<double, 3>> best;
  const double n0 = lx / dx;
  const long lo = std::max(4L, static_cast<long>(std::floor(n0 / 2)));
  const long hi = std::min(static_cast<long>(std::ceil(2 * n0)) + 1, lo + 2000000L);
  for (long nx = lo; nx <= hi; ++nx) {
    const double d = lx / static_cast<double>(nx);
    const double ny = ly / d;
    if (ny < 4 || std::abs(ny - std::round(ny)) > lattice_tolerance) continue;
    if (!best || std::abs(d - dx) < std::abs((*best)[0] - dx))
      best = std::array<double, 3>{d, double(nx), std::round(ny)};
  }
  return best;
}

constexpr double kMinSpacings = 4.0;   // particles across the domain and across each region
constexpr double kMaxParticles = 5e7;  // a guard against a mistyped spacing, not a solver limit

void physics_issues(const json& doc, std::vector<ManifestIssue>& issues) {
  const json* root = &doc;
  // Domain.
  const json* domain = at(root, "domain");
  const auto dmin = vec2(at(domain, "min"));
  const auto dmax = vec2(at(domain, "max"));
  std::optional<Box> box;
  if (dmin && dmax) {
    bool ok = true;
    for (int a = 0; a < 2; ++a) {
      if (!((*dmax)[a] > (*dmin)[a])) {
        ok = false;
        issues.push_back({"/domain/max/" + std::to_string(a), "must be > /domain/min/" + std::to_string(a) +
                                                                  " = " + num((*dmin)[a]) + ", got " +
                                                                  num((*dmax)[a])});
      }
    }
    if (ok) box = Box{*dmin, *dmax};
  }
  const json* sides = at(domain, "boundaries");
  auto side = [&](const char* name) { return string(at(sides, name)); };
  bool periodic[2] = {false, false};
  for (const auto& [a, b, axis] : {std::tuple{"left", "right", 0}, std::tuple{"bottom", "top", 1}}) {
    const auto sa = side(a);
    const auto sb = side(b);
    if (!sa || !sb) continue;
    if ((*sa == "periodic") != (*sb == "periodic")) {
      const bool a_periodic = *sa == "periodic";
      const char* other = a_periodic ? b : a;
      issues.push_back({std::string("/domain/boundaries/") + other,
                        std::string("must be \"periodic\" because /domain/boundaries/") +
                            (a_periodic ? a : b) + " is (periodic sides come in pairs), got " +
                            quote_json(a_periodic ? *sb : *sa)});
    }
    periodic[axis] = *sa == "periodic" && *sb == "periodic";
  }

  // Fluids.
  const json* fluids = at(root, "fluids");
  std::vector<std::string> fluid_names;
  if (fluids && fluids->is_object()) {
    for (const auto& [name, f] : fluids->items()) fluid_names.push_back(name);
    if (fluid_names.size() > 2) {
      issues.push_back({"/fluids", "expected at most 2 fluids (the solver is two-phase), got " +
                                       std::to_string(fluid_names.size()) + ": " + join(fluid_names, ", ")});
    }
  }
  if (const auto sigma = number(at(root, "surface_tension"));
      sigma && *sigma > 0 && fluid_names.size() == 1) {
    issues.push_back(
        {"/surface_tension", "must be 0 with a single fluid (there is no interface), got " + num(*sigma)});
  }

  // Method.
  const json* method = at(root, "method");
  const auto rs = number(at(method, "support_radius"));
  const auto ri = number(at(method, "subdomain_radius"));
  if (rs && ri && !(*ri < *rs)) {
    issues.push_back(
        {"/method/subdomain_radius", "must be < /method/support_radius = " + num(*rs) + ", got " + num(*ri)});
  }

  // Time.
  const json* time = at(root, "time");
  const auto fixed_dt = number(at(time, "fixed_dt"));
  const auto max_dt = number(at(time, "max_dt"));
  if (fixed_dt && max_dt && *fixed_dt > 0 && *max_dt > 0 && *fixed_dt > *max_dt) {
    issues.push_back({"/time/fixed_dt", "must be <= /time/max_dt = " + num(*max_dt) +
                                            " when both are set, got " + num(*fixed_dt)});
  }

  // Spacing against the domain.
  const auto dx = number(at(at(root, "particles"), "spacing"));
  bool lattice_ok = box.has_value() && dx && *dx > 0;
  if (lattice_ok) {
    const Vec2 length = box->max - box->min;
    const char* axis_name[2] = {"x", "y"};
    bool small_enough = true;
    for (int a = 0; a < 2; ++a) {
      if (*dx > length[a] / kMinSpacings * (1 + 1e-12)) {
        small_enough = false;
        issues.push_back({"/particles/spacing", "must leave at least 4 spacings across the domain's " +
                                                    std::string(axis_name[a]) + " extent " + num(length[a]) +
                                                    " (spacing <= " + num(length[a] / kMinSpacings) +
                                                    "), got " + num(*dx)});
      }
    }
    // A period shorter than twice the neighbour radius (support + sub-domain) would make a particle
    // meet another one from both sides at once: the stencils are then wrong and the pressure solve
    // breaks down (seen on a 4-column channel).
    if (rs && ri) {
      for (int a = 0; a < 2; ++a) {
        const double needed = 2.0 * (*rs + *ri) * *dx;
        if (periodic[a] && !(length[a] > needed * (1 + 1e-12))) {
          small_enough = false;
          issues.push_back({"/particles/spacing",
                            "must leave more than 2 (support_radius + subdomain_radius) = " + num(2.0 * (*rs + *ri)) +
                                " spacings across the periodic " + std::string(axis_name[a]) + " extent " +
                                num(length[a]) + " (spacing < " + num(length[a] / (2.0 * (*rs + *ri))) + "), got " +
                                num(*dx)});
        }
      }
    }
    if (small_enough) {
      double ratio[2] = {length.x() / *dx, length.y() / *dx};
      if (ratio[0] * ratio[1] > kMaxParticles) {
        small_enough = false;
        issues.push_back({"/particles/spacing", "must give at most " + num(kMaxParticles) +
                                                    " lattice points, got " + num(ratio[0]) + " x " +
                                                    num(ratio[1]) + " at spacing " + num(*dx)});
      }
    }
    if (small_enough) {
      std::vector<std::string> bad;
      for (int a = 0; a < 2; ++a) {
        const double ratio = length[a] / *dx;
        if (std::abs(ratio - std::round(ratio)) > lattice_tolerance) {
          bad.push_back("L_" + std::string(axis_name[a]) + " / dx = " + num(length[a]) + " / " + num(*dx) +
                        " = " + num(ratio));
        }
      }
      if (!bad.empty()) {
        std::string hint;
        if (const auto best = nearest_valid_spacing(length.x(), length.y(), *dx)) {
          hint = "; nearest valid spacing " + num((*best)[0]) + " (" + num((*best)[1]) + " x " +
                 num((*best)[2]) + " intervals)";
        } else {
          hint = "; no spacing near it divides both sides (their ratio is not a simple fraction)";
        }
        issues.push_back({"/particles/spacing",
                          "must divide the domain into whole numbers of spacings on each axis (within " +
                              num(lattice_tolerance) + " dx), got " + join(bad, " and ") + hint});
      }
    }
    lattice_ok = small_enough;
  }

  // Fill.
  const json* fill = at(root, "fill");
  if (fill && fill->is_array()) {
    for (std::size_t i = 0; i < fill->size(); ++i) {
      const std::string base = "/fill/" + std::to_string(i);
      const json* entry = at(fill, i);
      if (const auto name = string(at(entry, "fluid"));
          name && fluids && fluids->is_object() && !fluids->contains(*name)) {
        std::vector<std::string> q;
        for (const auto& n : fluid_names) q.push_back(quote_json(n));
        issues.push_back({base + "/fluid", "expected a fluid defined under /fluids (" + join(q, ", ") +
                                               "), got " + quote_json(*name) +
                                               did_you_mean(*name, fluid_names)});
      }
      const json* region = at(entry, "region");
      const RegionShape shape = region_shape(region, box);
      const std::string rwhere = base + "/region";
      if (shape.type == "box" && shape.bounds) {
        for (int a = 0; a < 2; ++a) {
          if (!(shape.bounds->max[a] > shape.bounds->min[a])) {
            issues.push_back({rwhere + "/box/max/" + std::to_string(a),
                              "must be > " + rwhere + "/box/min/" + std::to_string(a) + " = " +
                                  num(shape.bounds->min[a]) + ", got " + num(shape.bounds->max[a])});
          }
        }
      }
      if (shape.type == "polygon" && shape.bounds) {
        const json& pts = (*region)["polygon"]["points"];
        const double area = std::abs(polygon_area(pts));
        const double scale = (shape.bounds->max - shape.bounds->min).squaredNorm();
        if (!(area > 1e-12 * scale)) {
          issues.push_back(
              {rwhere + "/polygon/points", "expected a polygon of non-zero area, got area " + num(area)});
        }
      }
      if (shape.type == "sine_layer" && periodic[0] && box) {
        const auto wavelength = number(at(at(region, "sine_layer"), "wavelength"));
        const double lx = box->max.x() - box->min.x();
        if (wavelength && *wavelength > 0) {
          const double waves = lx / *wavelength;
          if (std::abs(waves - std::round(waves)) > 1e-6 * std::max(1.0, waves) || std::round(waves) < 1) {
            issues.push_back({rwhere + "/sine_layer/wavelength",
                              "must divide the periodic x length " + num(lx) +
                                  " (else the layer jumps across the periodic boundary), got " +
                                  num(*wavelength)});
          }
        }
      }
      if (box && shape.bounds) {
        const Vec2 length = box->max - box->min;
        bool inside = true;
        for (int a = 0; a < 2; ++a) {
          const double tol = 1e-9 * length[a];
          inside = inside && shape.bounds->min[a] >= box->min[a] - tol &&
                   shape.bounds->max[a] <= box->max[a] + tol;
        }
        if (!inside) {
          auto range = [](double lo, double hi) { return "[" + num(lo) + ", " + num(hi) + "]"; };
          issues.push_back({rwhere, "must lie inside the domain box " + range(box->min.x(), box->max.x()) +
                                        " x " + range(box->min.y(), box->max.y()) + ", got a " + shape.type +
                                        " spanning " + range(shape.bounds->min.x(), shape.bounds->max.x()) +
                                        " x " + range(shape.bounds->min.y(), shape.bounds->max.y())});
        } else if (lattice_ok && shape.extent && *shape.extent < kMinSpacings * *dx * (1 - 1e-9)) {
          issues.push_back({rwhere, "must be at least 4 particle spacings (4 dx = " +
                                        num(kMinSpacings * *dx) + ") across its " +
                                        (shape.type == "sine_layer" ? "thinnest part" : "smallest extent") +
                                        ", got " + num(*shape.extent)});
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Conversion of a valid, resolved manifest to the engine's structs.

BoundaryType boundary_type(const std::string& s) {
  if (s == "slip") return BoundaryType::slip;
  if (s == "periodic") return BoundaryType::periodic;
  return BoundaryType::no_slip;
}

Vec2 to_vec2(const json& j) { return Vec2(j.at(0).get<double>(), j.at(1).get<double>()); }

Region to_region(const json& region) {
  const std::string type = region.begin().key();
  const json& r = region.begin().value();
  if (type == "box") return BoxRegion{to_vec2(r.at("min")), to_vec2(r.at("max"))};
  if (type == "circle") return CircleRegion{to_vec2(r.at("center")), r.at("radius").get<double>()};
  if (type == "ellipse") return EllipseRegion{to_vec2(r.at("center")), to_vec2(r.at("semi_axes"))};
  if (type == "polygon") {
    PolygonRegion p;
    for (const json& v : r.at("points")) p.points.push_back(to_vec2(v));
    return p;
  }
  SineLayerRegion s;
  s.below = r.at("side").get<std::string>() == "below";
  s.mean = r.at("mean").get<double>();
  s.amplitude = r.at("amplitude").get<double>();
  s.wavelength = r.at("wavelength").get<double>();
  s.phase = r.at("phase").get<double>();
  return s;
}

CaseSpec to_case_spec(const json& doc) {
  CaseSpec spec;
  spec.name = doc.at("name").get<std::string>();
  const json& domain = doc.at("domain");
  spec.domain.min = to_vec2(domain.at("min"));
  spec.domain.max = to_vec2(domain.at("max"));
  const json& b = domain.at("boundaries");
  spec.boundaries.left = boundary_type(b.at("left").get<std::string>());
  spec.boundaries.right = boundary_type(b.at("right").get<std::string>());
  spec.boundaries.bottom = boundary_type(b.at("bottom").get<std::string>());
  spec.boundaries.top = boundary_type(b.at("top").get<std::string>());
  spec.domain.periodic_x = spec.boundaries.left == BoundaryType::periodic;
  spec.domain.periodic_y = spec.boundaries.bottom == BoundaryType::periodic;
  spec.gravity = to_vec2(doc.at("gravity"));
  std::map<std::string, int> index;
  for (const auto& [name, f] : doc.at("fluids").items()) {  // sorted by name: the phase index
    Fluid fluid;
    fluid.name = name;
    fluid.density = f.at("density").get<double>();
    fluid.viscosity = f.contains("viscosity") ? f.at("viscosity").get<double>()
                                              : f.at("kinematic_viscosity").get<double>() * fluid.density;
    index[name] = static_cast<int>(spec.fluids.size());
    spec.fluids.push_back(fluid);
  }
  spec.surface_tension = doc.at("surface_tension").get<double>();
  for (const json& e : doc.at("fill")) {
    FillEntry entry;
    entry.fluid = index.at(e.at("fluid").get<std::string>());
    entry.region = to_region(e.at("region"));
    entry.velocity = to_vec2(e.at("velocity"));
    if (e.contains("velocity_field")) {
      const json& tg = e.at("velocity_field").at("taylor_green");
      entry.taylor_green = TaylorGreenVelocity{tg.at("amplitude").get<double>(),
                                               tg.at("wavelength").get<double>(), to_vec2(tg.at("origin"))};
    }
    spec.fill.push_back(std::move(entry));
  }
  spec.spacing = doc.at("particles").at("spacing").get<double>();
  spec.layout = doc.at("particles").at("layout").get<std::string>() == "conforming" ? ParticleLayout::conforming
                                                                                    : ParticleLayout::lattice;
  const json& m = doc.at("method");
  spec.method.jump_condition = m.at("jump_condition").get<std::string>() == "low-viscosity"
                                   ? JumpCondition::low_viscosity
                                   : JumpCondition::high_viscosity;
  spec.method.support_radius = m.at("support_radius").get<double>();
  spec.method.subdomain_radius = m.at("subdomain_radius").get<double>();
  spec.method.quadrature_points = m.at("quadrature_points").get<int>();
  spec.method.gradient_radius = m.at("gradient_radius").get<double>();
  spec.method.centre_term = m.at("centre_term").get<std::string>() == "nodal" ? mlpgr::CentreTerm::nodal : mlpgr::CentreTerm::mls;
  spec.method.shifting = m.at("shifting").get<bool>();
  spec.method.snap_interface = m.at("snap_interface").get<bool>();
  spec.method.tangential_stress = m.at("tangential_stress").get<bool>();
  spec.method.shifting_coefficient = m.at("shifting_coefficient").get<double>();
  spec.method.remesh_interval = m.at("remesh_interval").get<int>();
  spec.method.remesh_travel = m.at("remesh_travel").get<double>();
  spec.method.position_update = m.at("position_update").get<std::string>() == "first-order"
                                    ? PositionUpdate::first_order
                                    : PositionUpdate::second_order;
  spec.method.viscous_term = m.at("viscous_term").get<std::string>() == "implicit"
                                 ? ViscousTerm::implicit_euler
                                 : ViscousTerm::explicit_euler;
  spec.method.solver_fallback = m.at("solver_fallback").get<bool>();
  spec.method.solver =
      m.at("solver").get<std::string>() == "umfpack"    ? LinearSolverKind::umfpack
      : m.at("solver").get<std::string>() == "bicgstab" ? LinearSolverKind::bicgstab_ilut
                                                        : LinearSolverKind::gmres_amg;
  spec.method.solver_tolerance = m.at("solver_tolerance").get<double>();
  spec.method.solver_max_iterations = m.at("solver_max_iterations").get<int>();
  spec.method.preconditioner_reuse = m.at("preconditioner_reuse").get<int>();
  spec.method.pressure_extrapolation = m.at("pressure_extrapolation").get<bool>();
  spec.method.preconditioner_remap = m.at("preconditioner_remap").get<bool>();
  spec.method.interface_radius = m.at("interface_radius").get<double>();
  spec.method.interface_threshold = m.at("interface_threshold").get<double>();
  spec.method.curvature_radius = m.at("curvature_radius").get<double>();
  spec.method.curvature_smoothing = m.at("curvature_smoothing").get<double>();
  const json& t = doc.at("time");
  spec.time.end = t.at("end").get<double>();
  spec.time.cfl = t.at("cfl").get<double>();
  spec.time.max_dt = t.at("max_dt").get<double>();
  spec.time.fixed_dt = t.at("fixed_dt").get<double>();
  spec.time.viscous_factor = t.at("viscous_factor").get<double>();
  spec.time.gravity_factor = t.at("gravity_factor").get<double>();
  spec.time.capillary_factor = t.at("capillary_factor").get<double>();
  return spec;
}

OutputOptions to_output(const json& doc) {
  const json& o = doc.at("output");
  OutputOptions out;
  out.snapshot_interval = o.at("snapshot_interval").get<double>();
  out.checkpoint_interval_wall = o.at("checkpoint_interval_wall").get<double>();
  out.checkpoint_interval_steps = o.at("checkpoint_interval_steps").get<std::int64_t>();
  out.keep_checkpoints = o.at("keep_checkpoints").get<int>();
  return out;
}

// Fill coverage and particles per fluid, on the real lattice (run only when everything else passed).
void lattice_issues(const CaseSpec& spec, std::vector<ManifestIssue>& issues) {
  std::vector<Vec2> points;
  try {
    points = fluid_lattice(spec);
  } catch (const InputError& e) {
    issues.push_back(
        {"/particles/spacing", std::string("expected a lattice that fits the domain: ") + e.what()});
    return;
  }
  std::vector<std::size_t> per_fluid(spec.fluids.size(), 0), per_entry(spec.fill.size(), 0);
  std::size_t uncovered = 0;
  Vec2 example = Vec2::Zero();
  for (const Vec2& x : points) {
    const int k = fill_entry_at(spec, x);
    if (k < 0) {
      if (uncovered++ == 0) example = x;
      continue;
    }
    ++per_fluid[static_cast<std::size_t>(spec.fill[static_cast<std::size_t>(k)].fluid)];
    for (std::size_t e = 0; e <= static_cast<std::size_t>(k); ++e) {
      if (e == static_cast<std::size_t>(k) || contains(spec.fill[e].region, x)) ++per_entry[e];
    }
  }
  if (uncovered > 0) {
    issues.push_back(
        {"/fill", "must give every lattice point a fluid (start with a box over the whole domain), got " +
                      std::to_string(uncovered) + " of " + std::to_string(points.size()) +
                      " points in no region, e.g. (" + num(example.x()) + ", " + num(example.y()) + ")"});
  }
  for (std::size_t e = 0; e < spec.fill.size(); ++e) {
    if (per_entry[e] == 0) {
      issues.push_back(
          {"/fill/" + std::to_string(e) + "/region",
           "must contain at least one lattice point (spacing " + num(spec.spacing) + "), got none"});
    }
  }
  for (std::size_t f = 0; f < spec.fluids.size(); ++f) {
    if (per_fluid[f] == 0) {
      issues.push_back(
          {"/fluids/" + escape_segment(spec.fluids[f].name),
           "must get particles, got none: no lattice point ends up with this fluid after the fill "
           "(painter's order, later entries win)"});
    }
  }
}

struct Resolved {
  json doc;
  ResolvedCase result;
};

// Defaults, physics and lattice checks of a manifest without "sweep"; the schema issues are already
// in `issues`. Returns the resolved case when no issue was found at all.
std::optional<Resolved> resolve_collect(const json& manifest, std::vector<ManifestIssue>& issues) {
  json doc = manifest;
  if (!doc.is_object()) return std::nullopt;
  doc.erase("sweep");
  std::vector<const json*> root;
  expand(&schema_json(), root);
  fill_defaults(doc, root);
  // output.snapshot_interval defaults to time.end / 100 (a rule, so it lives here, not in the schema).
  if (json* output = doc.contains("output") && doc["output"].is_object() ? &doc["output"] : nullptr;
      output && !output->contains("snapshot_interval")) {
    if (const auto end = number(at(at(&doc, "time"), "end")); end && *end > 0)
      (*output)["snapshot_interval"] = *end / 100.0;
  }
  physics_issues(doc, issues);
  if (!issues.empty()) return std::nullopt;
  Resolved r;
  r.result.spec = to_case_spec(doc);
  lattice_issues(r.result.spec, issues);
  if (!issues.empty()) return std::nullopt;
  r.result.output = to_output(doc);
  r.result.json = doc.dump(2) + "\n";
  r.result.hash = case_hash(doc);
  r.doc = std::move(doc);
  return r;
}

// ---------------------------------------------------------------------------------------------
// Sweeps

struct SweepKey {
  std::string key;
  std::vector<std::string> paths;
  std::vector<json> values;
  std::string label;
  std::vector<std::string> texts;  // the values as they appear in job suffixes
};

std::string sanitise(const std::string& s) {
  std::string out;
  for (char c : s) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' ||
                    c == '+' || c == '-';
    out += ok ? c : '-';
  }
  return out;
}

std::string value_text(const json& v, bool full) {
  if (v.is_string()) return sanitise(v.get<std::string>());
  if (v.is_number_float() && !full) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v.get<double>());
    return sanitise(buf);
  }
  return sanitise(v.dump());
}

bool path_matches(const std::string& issue_where, const std::string& path_pointer) {
  auto prefix = [](const std::string& a, const std::string& b) {  // a is b or an ancestor of b
    return b == a || (b.size() > a.size() && b.compare(0, a.size(), a) == 0 && b[a.size()] == '/');
  };
  return !issue_where.empty() && (prefix(issue_where, path_pointer) || prefix(path_pointer, issue_where));
}

constexpr std::size_t kMaxSweepJobs = 10000;

std::vector<SweepJob> validate_all(const json& manifest, const std::string& label,
                                   std::vector<ManifestIssue> issues, ResolvedCase* base_out) {
  const auto schema = schema_issues(manifest);
  issues.insert(issues.end(), schema.begin(), schema.end());
  const auto base = resolve_collect(manifest, issues);
  if (!issues.empty() || !base) throw ManifestError(label, std::move(issues));
  if (base_out) *base_out = base->result;

  json without_sweep = manifest;
  without_sweep.erase("sweep");
  const json* sweep = at(&manifest, "sweep");
  if (!sweep || sweep->empty()) return {SweepJob{"", without_sweep.dump(2) + "\n", base->result}};

  // Keys: every path must name a value of the resolved case (defaults included).
  std::vector<SweepKey> keys;
  std::set<std::string> seen_paths;
  for (const auto& [key, values] : sweep->items()) {
    SweepKey k{key, split(key, ','), values.get<std::vector<json>>(), "", {}};
    const std::string where = "/sweep/" + escape_segment(key);
    for (const std::string& path : k.paths) {
      const auto segments = split(path, '.');
      if (segments[0] == "format" || segments[0] == "name" || segments[0] == "sweep") {
        issues.push_back(
            {where, "expected a path to a value the sweep may vary (not format, name or sweep), got " +
                        quote_json(path)});
        continue;
      }
      if (!instance_at(base->doc, segments)) {
        std::size_t depth = 0;  // how many leading segments exist
        while (instance_at(base->doc,
                           std::vector<std::string>(segments.begin(), segments.begin() + long(depth) + 1)))
          ++depth;
        issues.push_back({where, "expected a dotted path to a value of the case (defaults included), got " +
                                     quote_json(path) + ": " +
                                     (depth == 0 ? std::string("the case") : pointer_of(segments, depth)) +
                                     " has no " + quote_json(segments[depth])});
        continue;
      }
      if (!seen_paths.insert(path).second)
        issues.push_back({where, "expected each path once in the sweep, got " + quote_json(path) + " again"});
    }
    keys.push_back(std::move(k));
  }
  std::size_t total = 1;
  for (const SweepKey& k : keys) total = std::min(total * k.values.size(), kMaxSweepJobs + 1);
  if (total > kMaxSweepJobs) {
    issues.push_back(
        {"/sweep", "expected at most " + std::to_string(kMaxSweepJobs) + " combinations, got more"});
  }
  if (!issues.empty()) throw ManifestError(label, std::move(issues));

  // Suffix labels: the last path segment, or the whole path where two keys would share it.
  std::map<std::string, int> label_count;
  for (SweepKey& k : keys) ++label_count[split(k.paths[0], '.').back()];
  for (SweepKey& k : keys) {
    const std::string last = split(k.paths[0], '.').back();
    k.label = sanitise(label_count[last] > 1 ? k.paths[0] : last);
    for (bool full : {false, true}) {
      k.texts.clear();
      for (const json& v : k.values) k.texts.push_back(value_text(v, full));
      if (std::set<std::string>(k.texts.begin(), k.texts.end()).size() == k.texts.size()) break;
    }
  }

  const std::string name = manifest.at("name").get<std::string>();
  std::vector<SweepJob> jobs;
  std::vector<std::size_t> choice(keys.size(), 0);
  for (std::size_t n = 0; n < total; ++n) {
    json job = without_sweep;
    std::vector<std::string> parts;
    for (std::size_t i = 0; i < keys.size(); ++i) {
      for (const std::string& path : keys[i].paths) {
        if (auto issue = set_path(job, path, keys[i].values[choice[i]], &base->doc)) {
          issues.push_back({"/sweep/" + escape_segment(keys[i].key), issue->message});
        }
      }
      parts.push_back(keys[i].label + "-" + keys[i].texts[choice[i]]);
    }
    const std::string suffix = join(parts, "_");
    job["name"] = name + "_" + suffix;
    std::vector<ManifestIssue> job_issues = schema_issues(job);
    auto resolved = resolve_collect(job, job_issues);
    for (const ManifestIssue& issue : job_issues) {
      std::string where = "/sweep";
      for (std::size_t i = 0; i < keys.size() && where == "/sweep"; ++i) {
        for (const std::string& path : keys[i].paths) {
          if (path_matches(issue.where, pointer_of(split(path, '.')))) {
            where = "/sweep/" + escape_segment(keys[i].key) + "/" + std::to_string(choice[i]);
            break;
          }
        }
      }
      issues.push_back({where, "in job " + quote_json(suffix) + ": " + issue.where + ": " + issue.message});
    }
    if (resolved) jobs.push_back(SweepJob{suffix, job.dump(2) + "\n", resolved->result});
    // Odometer: the last key varies fastest.
    for (std::size_t i = keys.size(); i-- > 0;) {
      if (++choice[i] < keys[i].values.size()) break;
      choice[i] = 0;
    }
  }
  if (!issues.empty()) throw ManifestError(label, std::move(issues));
  return jobs;
}

std::string read_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) {
    std::error_code ec;
    const bool exists = std::filesystem::exists(file, ec);
    throw ManifestError(file.string(), {{"", exists ? "cannot read the file" : "no such file"}});
  }
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

json prepare(std::string_view text, const std::string& label, std::span<const std::string> sets,
             std::vector<ManifestIssue>& issues) {
  json doc;
  if (!parse_collect(text, doc, issues)) throw ManifestError(label, std::move(issues));
  for (const std::string& s : sets) {
    try {
      apply_set(doc, s, label);
    } catch (const ManifestError& e) {
      issues.insert(issues.end(), e.issues().begin(), e.issues().end());
    }
  }
  return doc;
}

}  // namespace

ManifestError::ManifestError(std::string label, std::vector<ManifestIssue> issues)
    : InputError([&] {
        // Same (where, message) twice says nothing new.
        std::vector<ManifestIssue> unique;
        for (const auto& i : issues) {
          if (std::none_of(unique.begin(), unique.end(), [&](const ManifestIssue& u) {
                return u.where == i.where && u.message == i.message;
              })) {
            unique.push_back(i);
          }
        }
        issues = std::move(unique);
        std::string text;
        for (const auto& i : issues)
          text += label + ": " + (i.where.empty() ? "" : i.where + ": ") + i.message + "\n";
        text += std::to_string(issues.size()) + (issues.size() == 1 ? " error" : " errors") +
                "; nothing was run.";
        return text;
      }()),
      label_(std::move(label)),
      issues_(std::move(issues)) {}

json parse_manifest(std::string_view text, const std::string& label) {
  json doc;
  std::vector<ManifestIssue> issues;
  parse_collect(text, doc, issues);
  if (!issues.empty()) throw ManifestError(label, std::move(issues));
  return doc;
}

void apply_set(json& manifest, std::string_view assignment, const std::string& label) {
  const std::size_t eq = assignment.find('=');
  if (eq == std::string_view::npos || eq == 0) {
    throw ManifestError(
        label, {{"", "--set: expected KEY=VALUE with KEY a dotted path (e.g. particles.spacing=0.01), got " +
                         quote_json(assignment)}});
  }
  const std::string key(assignment.substr(0, eq));
  const std::string text(assignment.substr(eq + 1));
  json value = json::parse(text, nullptr, false);
  if (value.is_discarded()) {
    value = text;
    try {
      (void)value.dump();  // nlohmann checks UTF-8 only when writing
    } catch (const json::type_error&) {
      throw ManifestError(label, {{"", "--set " + key + ": the value is not valid UTF-8"}});
    }
  }
  if (!manifest.is_object())
    throw ManifestError(label, {{"", "--set " + key + ": expected the manifest to be an object"}});
  if (auto issue = set_path(manifest, key, value, nullptr)) {
    issue->message = "--set " + std::string(assignment) + ": " + issue->message;
    throw ManifestError(label, {*issue});
  }
}

std::vector<ManifestIssue> schema_issues(const json& manifest) {
  std::vector<ManifestIssue> out;
  std::vector<RawSchemaError> errors;
  try {
    errors = validate_with_schema(schema_json(), manifest);
  } catch (const std::runtime_error& e) {
    out.push_back({"", std::string("could not be validated: ") + e.what()});
    return out;
  }
  for (const RawSchemaError& e : errors) translate(e.path, e.description, manifest, out);
  std::vector<const json*> root;
  expand(&schema_json(), root);
  std::vector<std::string> path;
  property_name_issues(manifest, root, path, out);
  return out;
}

ResolvedCase resolve_case(const json& manifest, const std::string& label) {
  ResolvedCase base;
  validate_all(manifest, label, {}, &base);
  return base;
}

namespace {
// The keys that came after run directories were first written, with the behaviour before them.
constexpr LegacyKey kLegacyKeys[] = {{"method.position_update", "\"first-order\""},
                                     {"method.preconditioner_remap", "false"},
                                     {"method.preconditioner_reuse", "1"},
                                     {"method.pressure_extrapolation", "false"},
                                     {"method.remesh_travel", "0"},
                                     {"method.viscous_term", "\"explicit\""}};

// The object holding the last segment of a dotted path; nullptr when a segment on the way is
// missing or not an object (legacy keys are object members all the way down).
template <class Json>
Json* parent_of(Json& doc, const std::vector<std::string>& segments) {
  Json* cur = &doc;
  for (std::size_t i = 0; i + 1 < segments.size(); ++i) {
    if (!cur->is_object() || !cur->contains(segments[i])) return nullptr;
    cur = &cur->at(segments[i]);
  }
  return cur->is_object() ? cur : nullptr;
}
}  // namespace

std::span<const LegacyKey> legacy_keys() { return kLegacyKeys; }

bool has_dotted_path(const json& doc, std::string_view dotted) {
  const auto segments = split(dotted, '.');
  const json* parent = parent_of(doc, segments);
  return parent != nullptr && parent->contains(segments.back());
}

std::vector<std::string> add_legacy_keys(json& resolved) {
  std::vector<std::string> added;
  for (const LegacyKey& k : kLegacyKeys) {
    const auto segments = split(k.path, '.');
    json* parent = parent_of(resolved, segments);
    if (parent == nullptr || parent->contains(segments.back())) continue;
    (*parent)[segments.back()] = json::parse(k.value);
    added.emplace_back(k.path);
  }
  return added;
}

std::string case_hash(const json& resolved_in) {
  json resolved = resolved_in;
  for (const LegacyKey& k : kLegacyKeys) {
    const auto segments = split(k.path, '.');
    json* parent = parent_of(resolved, segments);
    const std::string& last = segments.back();
    if (parent != nullptr && parent->contains(last) && (*parent)[last] == json::parse(k.value)) parent->erase(last);
  }
  // FNV-1a 64 (Fowler, Noll, Vo): offset basis 14695981039346656037, prime 1099511628211.
  std::uint64_t h = 14695981039346656037ULL;
  for (unsigned char c : resolved.dump()) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

ResolvedCase load_case(const std::filesystem::path& file, std::span<const std::string> sets) {
  return load_case_text(read_file(file), file.string(), sets);
}

ResolvedCase load_case_text(std::string_view text, const std::string& label,
                            std::span<const std::string> sets) {
  std::vector<ManifestIssue> issues;
  const json doc = prepare(text, label, sets, issues);
  ResolvedCase base;
  validate_all(doc, label, std::move(issues), &base);
  return base;
}

std::vector<SweepJob> expand_sweep(const std::filesystem::path& file, std::span<const std::string> sets,
                                   ResolvedCase* base) {
  return expand_sweep_text(read_file(file), file.string(), sets, base);
}

std::vector<SweepJob> expand_sweep_text(std::string_view text, const std::string& label,
                                        std::span<const std::string> sets, ResolvedCase* base) {
  std::vector<ManifestIssue> issues;
  const json doc = prepare(text, label, sets, issues);
  return validate_all(doc, label, std::move(issues), base);
}

}  // namespace mlpgr::runner
