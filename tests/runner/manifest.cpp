// The case manifest (../shared/spec/interfaces.md §1.1, §2, §3; issue 4 part 1): malformed manifests
// are rejected with the JSON pointer of the problem, through the library and through the built
// `mlpgr-runner validate` (exit code 2, nothing created); valid ones resolve with every default, a
// stable hash, --set overrides and sweep expansion.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "manifest.hpp"
#include "mlpgr/case.hpp"

namespace {

namespace fs = std::filesystem;
using mlpgr::runner::ManifestError;
using nlohmann::json;

// A valid two-phase case (the Hysing bubble at a coarse spacing) that each malformed case breaks once.
json base_manifest() {
  return json::parse(R"({
    "format": "mlpgr-case-1",
    "name": "bubble",
    "domain": {"min": [0, 0], "max": [1, 2],
               "boundaries": {"left": "slip", "right": "slip", "bottom": "no-slip", "top": "no-slip"}},
    "gravity": [0, -0.98],
    "fluids": {"liquid": {"density": 1000, "viscosity": 10}, "gas": {"density": 100, "viscosity": 1}},
    "surface_tension": 24.5,
    "fill": [
      {"fluid": "liquid", "region": {"box": {"min": [0, 0], "max": [1, 2]}}},
      {"fluid": "gas", "region": {"circle": {"center": [0.5, 0.5], "radius": 0.25}}}
    ],
    "particles": {"spacing": 0.025},
    "time": {"end": 3.0}
  })");
}

struct Malformed {
  const char* what;
  std::function<void(json&)> edit;  // applied to base_manifest(); ignored when text is set
  const char* text = nullptr;       // raw manifest text instead
  std::vector<std::string> sets = {};
  const char* pointer = "";  // the expected `where` of one issue
  const char* says = "";     // ...and a piece of its message
};

std::vector<Malformed> malformed_cases() {
  return {
      {"JSON: a value is missing",
       nullptr,
       "{\n  \"format\": \"mlpgr-case-1\",\n  \"name\": ,\n}\n",
       {},
       "line 3, column 11",
       "invalid JSON"},
      {"JSON: a trailing comma",
       nullptr,
       "{\"format\": \"mlpgr-case-1\",\n\"name\": \"x\",\n}",
       {},
       "line 3, column 1",
       "invalid JSON"},
      {"JSON: the text ends early",
       nullptr,
       "{\"format\": \"mlpgr-case-1\"",
       {},
       "line 1, column 26",
       "invalid JSON"},
      {"JSON: a duplicate key",
       nullptr,
       R"({"format": "mlpgr-case-1", "name": "a", "time": {"end": 1, "end": 2}})",
       {},
       "/time",
       "duplicate key \"end\""},
      {"root is not an object", nullptr, "[1, 2]", {}, "", "expected an object"},
      {"wrong format tag",
       [](json& m) { m["format"] = "mlpgr-case-2"; },
       nullptr,
       {},
       "/format",
       "expected \"mlpgr-case-1\", got \"mlpgr-case-2\""},
      {"format missing",
       [](json& m) { m.erase("format"); },
       nullptr,
       {},
       "",
       "missing required key \"format\""},
      {"name with a space",
       [](json& m) { m["name"] = "my case"; },
       nullptr,
       {},
       "/name",
       "expected a string matching"},
      {"domain.min of the wrong type",
       [](json& m) { m["domain"]["min"] = "0,0"; },
       nullptr,
       {},
       "/domain/min",
       "expected a 2-vector [x, y], got \"0,0\""},
      {"gravity with three components",
       [](json& m) {
         m["gravity"] = {0, -1, 0};
       },
       nullptr,
       {},
       "/gravity",
       "expected a 2-vector"},
      {"unknown key at the root",
       [](json& m) {
         m["gravty"] = {0, -1};
       },
       nullptr,
       {},
       "",
       "unknown key \"gravty\" (description, domain, fill, fluids, format, gravity"},
      {"unknown key in boundaries",
       [](json& m) { m["domain"]["boundaries"]["bottum"] = "slip"; },
       nullptr,
       {},
       "/domain/boundaries",
       "unknown key \"bottum\""},
      {"unknown key in a fluid",
       [](json& m) { m["fluids"]["gas"]["viscousity"] = 1; },
       nullptr,
       {},
       "/fluids/gas",
       "unknown key \"viscousity\""},
      {"unknown key in a fill entry",
       [](json& m) { m["fill"][0]["colour"] = "blue"; },
       nullptr,
       {},
       "/fill/0",
       "unknown key \"colour\""},
      {"misspelt method key",
       [](json& m) {
         m["method"] = {{"sovler", "umfpack"}};
       },
       nullptr,
       {},
       "/method",
       "did you mean \"solver\"?"},
      {"no_slip for no-slip",
       [](json& m) { m["domain"]["boundaries"]["bottom"] = "no_slip"; },
       nullptr,
       {},
       "/domain/boundaries/bottom",
       "expected one of \"no-slip\", \"slip\", \"periodic\", got \"no_slip\""},
      {"cirle for circle",
       [](json& m) {
         m["fill"][1]["region"] = {{"cirle", {{"center", {0.5, 0.5}}, {"radius", 0.25}}}};
       },
       nullptr,
       {},
       "/fill/1/region",
       "unknown region type \"cirle\" (box, circle, ellipse, polygon, sine_layer)"},
      {"unknown jump condition",
       [](json& m) {
         m["method"] = {{"jump_condition", "high"}};
       },
       nullptr,
       {},
       "/method/jump_condition",
       "expected one of \"high-viscosity\", \"low-viscosity\""},
      {"unknown solver",
       [](json& m) {
         m["method"] = {{"solver", "cg"}};
       },
       nullptr,
       {},
       "/method/solver",
       "got \"cg\""},
      {"negative density",
       [](json& m) { m["fluids"]["gas"]["density"] = -100; },
       nullptr,
       {},
       "/fluids/gas/density",
       "must be > 0, got -100"},
      {"zero density",
       [](json& m) { m["fluids"]["liquid"]["density"] = 0; },
       nullptr,
       {},
       "/fluids/liquid/density",
       "must be > 0, got 0"},
      {"negative viscosity",
       [](json& m) { m["fluids"]["gas"]["viscosity"] = -1; },
       nullptr,
       {},
       "/fluids/gas/viscosity",
       "must be >= 0, got -1"},
      {"both viscosities",
       [](json& m) { m["fluids"]["gas"]["kinematic_viscosity"] = 0.01; },
       nullptr,
       {},
       "/fluids/gas",
       "expected exactly one of \"viscosity\" or \"kinematic_viscosity\", got both"},
      {"no viscosity",
       [](json& m) { m["fluids"]["gas"].erase("viscosity"); },
       nullptr,
       {},
       "/fluids/gas",
       "got neither"},
      {"density as a string",
       [](json& m) { m["fluids"]["gas"]["density"] = "100"; },
       nullptr,
       {},
       "/fluids/gas/density",
       "expected a number, got \"100\""},
      {"bad fluid name",
       [](json& m) {
         m["fluids"]["my gas"] = m["fluids"]["gas"];
         m["fluids"].erase("gas");
       },
       nullptr,
       {},
       "/fluids",
       "fluid name \"my gas\" is not valid"},
      {"three fluids",
       [](json& m) {
         m["fluids"]["oil"] = {{"density", 900}, {"viscosity", 1}};
       },
       nullptr,
       {},
       "/fluids",
       "expected at most 2 fluids"},
      {"negative surface tension",
       [](json& m) { m["surface_tension"] = -1; },
       nullptr,
       {},
       "/surface_tension",
       "must be >= 0, got -1"},
      {"surface tension without an interface",
       [](json& m) {
         m["fluids"].erase("gas");
         m["fill"].erase(1);
       },
       nullptr,
       {},
       "/surface_tension",
       "must be 0 with a single fluid"},
      {"region outside the domain",
       [](json& m) {
         m["fill"][1]["region"]["circle"]["center"] = {5.0, 0.5};
       },
       nullptr,
       {},
       "/fill/1/region",
       "must lie inside the domain box [0, 1] x [0, 2]"},
      {"region smaller than 4 dx",
       [](json& m) { m["fill"][1]["region"]["circle"]["radius"] = 0.04; },
       nullptr,
       {},
       "/fill/1/region",
       "must be at least 4 particle spacings"},
      {"box with max below min",
       [](json& m) {
         m["fill"][0]["region"]["box"]["max"] = {1.0, -1.0};
       },
       nullptr,
       {},
       "/fill/0/region/box/max/1",
       "must be > /fill/0/region/box/min/1"},
      {"region with two types",
       [](json& m) {
         m["fill"][1]["region"]["box"] = {{"min", {0, 0}}, {"max", {1, 1}}};
       },
       nullptr,
       {},
       "/fill/1/region",
       "expected exactly one region type (box, circle, ellipse, polygon, sine_layer), got 2: box, circle"},
      {"empty region",
       [](json& m) { m["fill"][1]["region"] = json::object(); },
       nullptr,
       {},
       "/fill/1/region",
       "got none"},
      {"polygon of two points",
       [](json& m) {
         m["fill"][1]["region"] = {{"polygon", {{"points", {{0.1, 0.1}, {0.5, 0.5}}}}}};
       },
       nullptr,
       {},
       "/fill/1/region/polygon/points",
       "expected at least 3 item(s)"},
      {"ellipse with a negative semi-axis",
       [](json& m) {
         m["fill"][1]["region"] = {{"ellipse", {{"center", {0.5, 0.5}}, {"semi_axes", {0.2, -0.1}}}}};
       },
       nullptr,
       {},
       "/fill/1/region/ellipse/semi_axes/1",
       "must be > 0, got -0.1"},
      {"sine side misspelt",
       [](json& m) {
         m["fill"][1]["region"] = {
             {"sine_layer", {{"side", "bellow"}, {"mean", 1}, {"amplitude", 0.1}, {"wavelength", 1}}}};
       },
       nullptr,
       {},
       "/fill/1/region/sine_layer/side",
       "did you mean \"below\"?"},
      {"sine wavelength not fitting the periodic length",
       [](json& m) {
         m["domain"]["boundaries"]["left"] = "periodic";
         m["domain"]["boundaries"]["right"] = "periodic";
         m["fill"][1]["region"] = {
             {"sine_layer", {{"side", "below"}, {"mean", 1}, {"amplitude", 0.1}, {"wavelength", 0.3}}}};
       },
       nullptr,
       {},
       "/fill/1/region/sine_layer/wavelength",
       "must divide the periodic x length 1"},
      {"a single periodic side",
       [](json& m) { m["domain"]["boundaries"]["left"] = "periodic"; },
       nullptr,
       {},
       "/domain/boundaries/right",
       "must be \"periodic\" because /domain/boundaries/left is"},
      {"a periodic extent shorter than twice the neighbour radius",
       [](json& m) {
         m["domain"]["boundaries"]["left"] = "periodic";
         m["domain"]["boundaries"]["right"] = "periodic";
         m["particles"]["spacing"] = 0.2;  // 5 spacings across x = 1, 6 needed
       },
       nullptr,
       {},
       "/particles/spacing",
       "spacings across the periodic x extent 1"},
      {"domain max below min",
       [](json& m) {
         m["domain"]["max"] = {-1.0, 2.0};
       },
       nullptr,
       {},
       "/domain/max/0",
       "must be > /domain/min/0 = 0, got -1"},
      {"spacing larger than the domain",
       [](json& m) { m["particles"]["spacing"] = 1.5; },
       nullptr,
       {},
       "/particles/spacing",
       "must leave at least 4 spacings across the domain's x extent 1"},
      {"zero spacing",
       [](json& m) { m["particles"]["spacing"] = 0; },
       nullptr,
       {},
       "/particles/spacing",
       "must be > 0, got 0"},
      {"spacing not dividing the domain",
       [](json& m) { m["particles"]["spacing"] = 0.03; },
       nullptr,
       {},
       "/particles/spacing",
       "nearest valid spacing 0.0303030303 (33 x 66 intervals)"},
      {"a fluid with no particles",
       [](json& m) {
         m["fill"].push_back(
             {{"fluid", "liquid"}, {"region", {{"box", {{"min", {0, 0}}, {"max", {1, 1}}}}}}});
       },
       nullptr,
       {},
       "/fluids/gas",
       "must get particles, got none"},
      {"the fill leaves points empty",
       [](json& m) { m["fill"].erase(0); },
       nullptr,
       {},
       "/fill",
       "must give every lattice point a fluid"},
      {"an undefined fluid in fill",
       [](json& m) { m["fill"][1]["fluid"] = "gass"; },
       nullptr,
       {},
       "/fill/1/fluid",
       "expected a fluid defined under /fluids (\"gas\", \"liquid\"), got \"gass\"; did you mean \"gas\"?"},
      {"fill entry without region",
       [](json& m) { m["fill"][1].erase("region"); },
       nullptr,
       {},
       "/fill/1",
       "missing required key \"region\""},
      {"end time zero",
       [](json& m) { m["time"]["end"] = 0; },
       nullptr,
       {},
       "/time/end",
       "must be > 0, got 0"},
      {"end time negative",
       [](json& m) { m["time"]["end"] = -1.5; },
       nullptr,
       {},
       "/time/end",
       "must be > 0, got -1.5"},
      {"cfl above 1",
       [](json& m) { m["time"]["cfl"] = 1.5; },
       nullptr,
       {},
       "/time/cfl",
       "must be in (0, 1], got 1.5"},
      {"quadrature points not an integer",
       [](json& m) {
         m["method"] = {{"quadrature_points", 8.5}};
       },
       nullptr,
       {},
       "/method/quadrature_points",
       "expected an integer, got 8.5"},
      {"sub-domain as large as the support",
       [](json& m) {
         m["method"] = {{"subdomain_radius", 3.0}};
       },
       nullptr,
       {},
       "/method/subdomain_radius",
       "must be < /method/support_radius = 2.5, got 3"},
      {"no checkpoints kept",
       [](json& m) {
         m["output"] = {{"keep_checkpoints", 0}};
       },
       nullptr,
       {},
       "/output/keep_checkpoints",
       "must be >= 1, got 0"},
      {"bad --set path: not an index",
       nullptr,
       nullptr,
       {"fill.x.velocity=[1,0]"},
       "/fill",
       "expected an array index in 0..1, got \"x\""},
      {"bad --set path: into a string",
       nullptr,
       nullptr,
       {"name.first=a"},
       "/name",
       "expected an object or array at /name"},
      {"bad --set: no =", nullptr, nullptr, {"particles.spacing"}, "", "--set: expected KEY=VALUE"},
      {"bad --set: empty segment", nullptr, nullptr, {"particles..spacing=1"}, "", "got an empty segment"},
      {"--set of an unknown key", nullptr, nullptr, {"methd.solver=umfpack"}, "", "unknown key \"methd\""},
      {"--set giving a bad value",
       nullptr,
       nullptr,
       {"fluids.gas.density=-5"},
       "/fluids/gas/density",
       "must be > 0, got -5"},
      {"sweep path naming nothing",
       [](json& m) {
         m["sweep"] = {{"fluids.gass.density", {1, 2}}};
       },
       nullptr,
       {},
       "/sweep/fluids.gass.density",
       "/fluids has no \"gass\""},
      {"sweep value giving a bad case",
       [](json& m) {
         m["sweep"] = {{"particles.spacing", {0.025, 0.03}}};
       },
       nullptr,
       {},
       "/sweep/particles.spacing/1",
       "nearest valid spacing"},
      {"sweep values not a list",
       [](json& m) {
         m["sweep"] = {{"particles.spacing", 0.025}};
       },
       nullptr,
       {},
       "/sweep/particles.spacing",
       "expected an array, got 0.025"},
      {"sweep over the name",
       [](json& m) {
         m["sweep"] = {{"name", {"a", "b"}}};
       },
       nullptr,
       {},
       "/sweep/name",
       "not format, name or sweep"},
      {"sweep path with bad syntax",
       [](json& m) {
         m["sweep"] = {{"particles..spacing", {0.025}}};
       },
       nullptr,
       {},
       "/sweep",
       "sweep path \"particles..spacing\" is not valid"},
  };
}

// Runs the library on one malformed case; returns the error (or fails).
std::optional<ManifestError> library_error(const Malformed& c) {
  const std::string text = c.text ? std::string(c.text) : [&] {
    json m = base_manifest();
    if (c.edit) c.edit(m);
    return m.dump(2);
  }();
  try {
    (void)mlpgr::runner::expand_sweep_text(text, "case.json", c.sets);
  } catch (const ManifestError& e) {
    return e;
  }
  return std::nullopt;
}

TEST(ManifestMalformed, AtLeastThirtyCases) { EXPECT_GE(malformed_cases().size(), 30u); }

TEST(ManifestMalformed, EachIsRejectedWithItsPointer) {
  for (const Malformed& c : malformed_cases()) {
    SCOPED_TRACE(c.what);
    const auto error = library_error(c);
    ASSERT_TRUE(error.has_value()) << "accepted";
    bool found = false;
    for (const auto& issue : error->issues())
      found = found || (issue.where == c.pointer && issue.message.find(c.says) != std::string::npos);
    EXPECT_TRUE(found) << "expected  " << c.pointer << ": ..." << c.says << "...\ngot\n" << error->what();
    // The printed form (style.md convention 5): "FILE: /pointer: message" lines, then the count.
    const std::string text = error->what();
    const std::string line = std::string("case.json: ") + (*c.pointer ? std::string(c.pointer) + ": " : "");
    EXPECT_NE(text.find(line), std::string::npos) << text;
    const std::size_t n = error->issues().size();
    EXPECT_NE(text.find(std::to_string(n) + (n == 1 ? " error" : " errors") + "; nothing was run."),
              std::string::npos);
  }
}

TEST(ManifestMalformed, AllErrorsAreReportedTogether) {
  json m = base_manifest();
  m["fluids"]["gas"]["density"] = -100;
  m["fluids"]["liquid"]["kinematic_viscosity"] = 0.01;
  m["domain"]["boundaries"]["top"] = "no_slip";
  m["fill"][1]["region"] = {{"cirle", {{"center", {0.5, 0.5}}, {"radius", 0.25}}}};
  m["method"] = {{"sovler", "umfpack"}, {"colour", 1}};
  m["time"]["end"] = 0;
  m["particles"]["spacing"] = 0.03;
  try {
    (void)mlpgr::runner::resolve_case(m, "case.json");
    FAIL() << "accepted";
  } catch (const ManifestError& e) {
    std::set<std::string> where;
    for (const auto& issue : e.issues()) where.insert(issue.where);
    for (const char* p : {"/fluids/gas/density", "/fluids/liquid", "/domain/boundaries/top", "/fill/1/region",
                          "/method", "/time/end", "/particles/spacing"}) {
      EXPECT_TRUE(where.count(p)) << p << " missing in\n" << e.what();
    }
    // Both unknown method keys, though valijson names only the first.
    EXPECT_NE(std::string(e.what()).find("unknown key \"colour\""), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("unknown key \"sovler\""), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("8 errors; nothing was run."), std::string::npos) << e.what();
  }
}

TEST(ManifestSyntax, LineAndColumnCountFromOne) {
  // The ':' after "name" is missing: the offending token is the string "x" at columns 10-12 of line 2;
  // the position is that of the last character read (nlohmann's convention), counted from 1.
  try {
    (void)mlpgr::runner::parse_manifest("{\"a\": 1,\n  \"name\" \"x\"}", "f.json");
    FAIL();
  } catch (const ManifestError& e) {
    ASSERT_EQ(e.issues().size(), 1u);
    EXPECT_EQ(e.issues()[0].where, "line 2, column 12");
    EXPECT_NE(std::string(e.what()).find("f.json: line 2, column 12: invalid JSON: syntax error"),
              std::string::npos)
        << e.what();
  }
}

// The two findings of the manifest fuzzer (scripts/fuzz.sh): both used to escape as internal errors
// (exit 1) instead of input errors (exit 2).
TEST(ManifestSyntax, NumberBeyondDoubleRangeIsAnInputError) {
  json m = base_manifest();
  std::string text = m.dump();
  const std::size_t at = text.find("\"spacing\":");
  ASSERT_NE(at, std::string::npos);
  text.insert(at + 10, "1e309,\"x\":");  // "spacing":1e309,"x":<old value>
  try {
    (void)mlpgr::runner::load_case_text(text, "f.json");
    FAIL() << "accepted 1e309";
  } catch (const ManifestError& e) {
    EXPECT_NE(std::string(e.what()).find("too large"), std::string::npos) << e.what();
  }
}

TEST(ManifestSet, InvalidUtf8ValueIsAnInputError) {
  const std::vector<std::string> sets = {"name=\xff\xfe"};
  try {
    (void)mlpgr::runner::load_case_text(base_manifest().dump(), "f.json", sets);
    FAIL() << "accepted invalid UTF-8";
  } catch (const ManifestError& e) {
    EXPECT_NE(std::string(e.what()).find("UTF-8"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------------------------------------
// Valid manifests

TEST(ManifestResolve, DefaultsAreFilledAndMatchTheEngineDefaults) {
  const auto r = mlpgr::runner::resolve_case(base_manifest(), "case.json");
  const json doc = json::parse(r.json);
  // Every default of the schema is written out in the resolved case.
  EXPECT_EQ(doc["description"], "");
  EXPECT_EQ(doc["method"]["jump_condition"], "high-viscosity");
  EXPECT_EQ(doc["method"]["solver"], "gmres-amg");
  EXPECT_EQ(doc["time"]["cfl"], 0.25);
  EXPECT_EQ(doc["fill"][1]["velocity"], json({0.0, 0.0}));
  EXPECT_EQ(doc["output"]["checkpoint_interval_wall"], 600.0);
  EXPECT_EQ(doc["output"]["checkpoint_interval_steps"], 0);
  EXPECT_EQ(doc["output"]["keep_checkpoints"], 3);
  EXPECT_DOUBLE_EQ(doc["output"]["snapshot_interval"].get<double>(), 3.0 / 100);  // the rule: time.end / 100
  EXPECT_FALSE(doc.contains("sweep"));
  // The schema's defaults are the engine's (MethodOptions, TimeOptions in mlpgr/case.hpp).
  const mlpgr::MethodOptions m;
  EXPECT_EQ(r.spec.method.jump_condition, m.jump_condition);
  EXPECT_EQ(r.spec.method.support_radius, m.support_radius);
  EXPECT_EQ(r.spec.method.subdomain_radius, m.subdomain_radius);
  EXPECT_EQ(r.spec.method.quadrature_points, m.quadrature_points);
  EXPECT_EQ(r.spec.method.gradient_radius, m.gradient_radius);
  EXPECT_EQ(r.spec.method.centre_term, m.centre_term);
  EXPECT_EQ(r.spec.method.shifting, m.shifting);
  EXPECT_EQ(r.spec.method.shifting_coefficient, m.shifting_coefficient);
  EXPECT_EQ(r.spec.method.remesh_interval, m.remesh_interval);
  EXPECT_EQ(r.spec.method.solver_fallback, m.solver_fallback);
  EXPECT_EQ(r.spec.method.solver, m.solver);
  EXPECT_EQ(r.spec.method.solver_tolerance, m.solver_tolerance);
  EXPECT_EQ(r.spec.method.solver_max_iterations, m.solver_max_iterations);
  EXPECT_EQ(r.spec.method.interface_radius, m.interface_radius);
  EXPECT_EQ(r.spec.method.interface_threshold, m.interface_threshold);
  EXPECT_EQ(r.spec.method.curvature_radius, m.curvature_radius);
  const mlpgr::TimeOptions t;
  EXPECT_EQ(r.spec.time.cfl, t.cfl);
  EXPECT_EQ(r.spec.time.max_dt, t.max_dt);
  EXPECT_EQ(r.spec.time.fixed_dt, t.fixed_dt);
  EXPECT_EQ(r.spec.time.viscous_factor, t.viscous_factor);
  EXPECT_EQ(r.spec.time.gravity_factor, t.gravity_factor);
  EXPECT_EQ(r.spec.time.capillary_factor, t.capillary_factor);
  EXPECT_EQ(r.output.keep_checkpoints, 3);
  // The rest of the conversion.
  ASSERT_EQ(r.spec.fluids.size(), 2u);
  EXPECT_EQ(r.spec.fluids[0].name, "gas");  // phase index = alphabetical order of the names
  EXPECT_EQ(r.spec.fluids[1].name, "liquid");
  EXPECT_EQ(r.spec.fill[1].fluid, 0);
  EXPECT_EQ(r.spec.boundaries.left, mlpgr::BoundaryType::slip);
  EXPECT_EQ(r.spec.boundaries.top, mlpgr::BoundaryType::no_slip);
  EXPECT_EQ(r.spec.gravity, mlpgr::Vec2(0.0, -0.98));
  EXPECT_EQ(r.spec.surface_tension, 24.5);
  EXPECT_TRUE(std::holds_alternative<mlpgr::CircleRegion>(r.spec.fill[1].region));
}

TEST(ManifestResolve, ResolvedCaseIsAFixedPoint) {
  // The resolved case validates again and resolves to itself, with the same hash.
  const auto r = mlpgr::runner::resolve_case(base_manifest(), "case.json");
  const auto again = mlpgr::runner::load_case_text(r.json, "case.json");
  EXPECT_EQ(again.json, r.json);
  EXPECT_EQ(again.hash, r.hash);
  EXPECT_TRUE(mlpgr::runner::schema_issues(json::parse(r.json)).empty());
}

TEST(ManifestResolve, KinematicViscosityAndVelocityField) {
  json m = base_manifest();
  m["fluids"]["gas"] = {{"density", 100}, {"kinematic_viscosity", 0.01}};
  m["fill"][1]["velocity"] = {0.0, 0.5};
  m["fill"][0]["velocity_field"] = {{"taylor_green", {{"amplitude", 2.0}, {"wavelength", 0.5}}}};
  const auto r = mlpgr::runner::resolve_case(m, "case.json");
  EXPECT_DOUBLE_EQ(r.spec.fluids[0].viscosity, 1.0);  // mu = nu rho
  EXPECT_EQ(r.spec.fill[1].velocity, mlpgr::Vec2(0.0, 0.5));
  ASSERT_TRUE(r.spec.fill[0].taylor_green.has_value());
  EXPECT_EQ(r.spec.fill[0].taylor_green->wavelength, 0.5);
  EXPECT_EQ(r.spec.fill[0].taylor_green->origin, mlpgr::Vec2(0.0, 0.0));
}

// FNV-1a 64, written out again from its definition (offset basis 0xcbf29ce484222325, prime 0x100000001b3).
std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : s) h = (h ^ c) * 0x100000001b3ULL;
  return h;
}

TEST(ManifestHash, IsFnv1aOfTheSortedCompactDump) {
  // Published FNV-1a 64 test vectors (Fowler/Noll/Vo reference test suite).
  EXPECT_EQ(fnv1a("a"), 0xaf63dc4c8601ec8cULL);
  EXPECT_EQ(fnv1a("foobar"), 0x85944171f73967e8ULL);
  const json doc = json::parse(R"({"b": 1, "a": [1.5, "x"]})");
  char expected[17];
  std::snprintf(expected, sizeof expected, "%016llx",
                static_cast<unsigned long long>(fnv1a(R"({"a":[1.5,"x"],"b":1})")));
  EXPECT_EQ(mlpgr::runner::case_hash(doc), expected);
}

TEST(ManifestHash, ALegacyKeyAtItsLegacyValueIsLeftOut) {
  // method.position_update came after run directories were first written: a case.json without it
  // (first-order, the behaviour then) keeps its hash, and add_legacy_keys restores the value.
  json legacy = json::parse(mlpgr::runner::resolve_case(base_manifest(), "a.json").json);
  ASSERT_EQ(legacy["method"]["position_update"], "second-order");  // the default now
  const std::string second = mlpgr::runner::case_hash(legacy);
  legacy["method"]["position_update"] = "first-order";
  const std::string first = mlpgr::runner::case_hash(legacy);
  EXPECT_NE(first, second);
  legacy["method"].erase("position_update");
  EXPECT_EQ(mlpgr::runner::case_hash(legacy), first);
  const std::vector<std::string> added = mlpgr::runner::add_legacy_keys(legacy);
  ASSERT_EQ(added, std::vector<std::string>{"method.position_update"});
  EXPECT_EQ(legacy["method"]["position_update"], "first-order");
  EXPECT_TRUE(mlpgr::runner::add_legacy_keys(legacy).empty());
  EXPECT_EQ(mlpgr::runner::resolve_case(legacy, "legacy.json").spec.method.position_update,
            mlpgr::PositionUpdate::first_order);
}

TEST(ManifestHash, LaterLegacyKeysAtTheirLegacyValuesAreLeftOutToo) {
  // method.preconditioner_reuse (an integer) and method.pressure_extrapolation (a boolean) came
  // later still: without them a case.json keeps the hash it had, and the runs it belongs to go on
  // building the hierarchy in every step (1) and warm-starting from p^n alone (false).
  struct Later {
    const char* key;
    json now, before;
  };
  for (const Later& k : {Later{"preconditioner_reuse", 10, 1}, Later{"pressure_extrapolation", true, false}}) {
    SCOPED_TRACE(k.key);
    json legacy = json::parse(mlpgr::runner::resolve_case(base_manifest(), "a.json").json);
    ASSERT_EQ(legacy["method"][k.key], k.now);  // the default now
    const std::string now = mlpgr::runner::case_hash(legacy);
    legacy["method"][k.key] = k.before;
    const std::string before = mlpgr::runner::case_hash(legacy);
    EXPECT_NE(before, now);
    legacy["method"].erase(k.key);
    EXPECT_EQ(mlpgr::runner::case_hash(legacy), before);
    const std::vector<std::string> added = mlpgr::runner::add_legacy_keys(legacy);
    ASSERT_EQ(added, std::vector<std::string>{std::string("method.") + k.key});
    EXPECT_EQ(legacy["method"][k.key], k.before);
    const mlpgr::CaseSpec spec = mlpgr::runner::resolve_case(legacy, "legacy.json").spec;
    if (k.now.is_boolean()) {
      EXPECT_FALSE(spec.method.pressure_extrapolation);
    } else {
      EXPECT_EQ(spec.method.preconditioner_reuse, 1);
    }
  }
}

TEST(ManifestHash, RemeshTravelAtItsDefaultKeepsEarlierHashes) {
  // method.remesh_travel came later too, with its default (0: remesh by step count) the behaviour
  // before it: a case.json without it keeps its hash and resolves to 0; any other value is another case.
  json resolved = json::parse(mlpgr::runner::resolve_case(base_manifest(), "a.json").json);
  ASSERT_EQ(resolved["method"]["remesh_travel"], 0);
  const std::string with_default = mlpgr::runner::case_hash(resolved);
  json without = resolved;
  without["method"].erase("remesh_travel");
  EXPECT_EQ(mlpgr::runner::case_hash(without), with_default);
  EXPECT_EQ(mlpgr::runner::add_legacy_keys(without), std::vector<std::string>{"method.remesh_travel"});
  EXPECT_EQ(mlpgr::runner::resolve_case(without, "legacy.json").spec.method.remesh_travel, 0.0);
  resolved["method"]["remesh_travel"] = 0.8;
  EXPECT_NE(mlpgr::runner::case_hash(resolved), with_default);
  EXPECT_EQ(mlpgr::runner::resolve_case(resolved, "b.json").spec.method.remesh_travel, 0.8);
}

TEST(ManifestHash, PreconditionerRemapAtItsDefaultKeepsEarlierHashes) {
  // method.preconditioner_remap came later, with its default (false: build the hierarchy again when
  // the unknowns change) the behaviour before it: a case.json without it keeps its hash.
  json resolved = json::parse(mlpgr::runner::resolve_case(base_manifest(), "a.json").json);
  ASSERT_EQ(resolved["method"]["preconditioner_remap"], false);
  const std::string with_default = mlpgr::runner::case_hash(resolved);
  json without = resolved;
  without["method"].erase("preconditioner_remap");
  EXPECT_EQ(mlpgr::runner::case_hash(without), with_default);
  EXPECT_EQ(mlpgr::runner::add_legacy_keys(without), std::vector<std::string>{"method.preconditioner_remap"});
  EXPECT_FALSE(mlpgr::runner::resolve_case(without, "legacy.json").spec.method.preconditioner_remap);
  resolved["method"]["preconditioner_remap"] = true;
  EXPECT_NE(mlpgr::runner::case_hash(resolved), with_default);
  EXPECT_TRUE(mlpgr::runner::resolve_case(resolved, "b.json").spec.method.preconditioner_remap);
}

TEST(ManifestHash, StableAndSensitiveToValuesOnly) {
  const std::string h0 = mlpgr::runner::resolve_case(base_manifest(), "a.json").hash;
  EXPECT_EQ(mlpgr::runner::resolve_case(base_manifest(), "b.json").hash, h0);
  // Same case written differently: key order, whitespace, 1000 vs 1000.0, defaults spelled out.
  const std::string reordered = R"({"time": {"end": 3.0, "cfl": 0.25}, "particles": {"spacing": 0.025},
    "fill": [{"fluid": "liquid", "region": {"box": {"max": [1.0, 2.0], "min": [0.0, 0.0]}}},
             {"region": {"circle": {"radius": 0.25, "center": [0.5, 0.5]}}, "fluid": "gas", "velocity": [0, 0]}],
    "surface_tension": 24.5, "fluids": {"gas": {"viscosity": 1.0, "density": 100.0}, "liquid": {"density": 1000.0, "viscosity": 10.0}},
    "gravity": [0.0, -0.98], "domain": {"boundaries": {"top": "no-slip", "bottom": "no-slip", "right": "slip", "left": "slip"},
    "max": [1.0, 2.0], "min": [0.0, 0.0]}, "name": "bubble", "format": "mlpgr-case-1"})";
  EXPECT_EQ(mlpgr::runner::load_case_text(reordered, "c.json").hash, h0);
  // A changed value changes the hash.
  json m = base_manifest();
  m["particles"]["spacing"] = 0.0125;
  EXPECT_NE(mlpgr::runner::resolve_case(m, "d.json").hash, h0);
  m = base_manifest();
  m["method"] = {{"jump_condition", "low-viscosity"}};
  EXPECT_NE(mlpgr::runner::resolve_case(m, "d.json").hash, h0);
}

TEST(ManifestSet, OverridesByDottedPathBeforeValidation) {
  const std::string text = base_manifest().dump();
  const std::vector<std::string> sets = {
      "particles.spacing=0.0125",    // a number
      "method.solver=umfpack",       // not JSON: a string; "method" is created
      "gravity=[0, -1]",             // a JSON array
      "fill.1.velocity=[0.1, 0.2]",  // an array element by index
      "fluids.gas.density=\"50\"",   // a JSON string would be wrong...
      "fluids.gas.density=50",       // ...and a later --set wins
      "output.snapshot_interval=0.5",
  };
  const auto r = mlpgr::runner::load_case_text(text, "case.json", sets);
  EXPECT_EQ(r.spec.spacing, 0.0125);
  EXPECT_EQ(r.spec.method.solver, mlpgr::LinearSolverKind::umfpack);
  EXPECT_EQ(r.spec.gravity, mlpgr::Vec2(0.0, -1.0));
  EXPECT_EQ(r.spec.fill[1].velocity, mlpgr::Vec2(0.1, 0.2));
  EXPECT_EQ(r.spec.fluids[0].density, 50.0);
  EXPECT_EQ(r.output.snapshot_interval, 0.5);
  // Applied before validation: a --set repairs an invalid file.
  json bad = base_manifest();
  bad["fluids"]["gas"]["density"] = -1;
  const std::vector<std::string> repair = {"fluids.gas.density=100"};
  EXPECT_NO_THROW((void)mlpgr::runner::load_case_text(bad.dump(), "case.json", repair));
  EXPECT_THROW((void)mlpgr::runner::load_case_text(bad.dump(), "case.json"), ManifestError);
}

TEST(ManifestSweep, CartesianProductInStableOrder) {
  json m = base_manifest();
  m["sweep"] = {{"particles.spacing", {0.025, 0.0125}},
                {"method.jump_condition", {"high-viscosity", "low-viscosity"}},
                {"fluids.gas.density,fluids.liquid.density", {100, 200, 400}}};
  const auto jobs = mlpgr::runner::expand_sweep_text(m.dump(), "case.json");
  ASSERT_EQ(jobs.size(), 2u * 2u * 3u);
  // Keys in sorted order (fluids..., method..., particles...), the last varying fastest.
  EXPECT_EQ(jobs[0].suffix, "density-100_jump-condition-high-viscosity_spacing-0.025");
  EXPECT_EQ(jobs[1].suffix, "density-100_jump-condition-high-viscosity_spacing-0.0125");
  EXPECT_EQ(jobs[2].suffix, "density-100_jump-condition-low-viscosity_spacing-0.025");
  EXPECT_EQ(jobs[4].suffix, "density-200_jump-condition-high-viscosity_spacing-0.025");
  std::set<std::string> suffixes, hashes;
  for (std::size_t i = 0; i < jobs.size(); ++i) {
    const auto& job = jobs[i];
    suffixes.insert(job.suffix);
    hashes.insert(job.resolved.hash);
    const json manifest = json::parse(job.manifest);
    EXPECT_FALSE(manifest.contains("sweep"));
    EXPECT_EQ(manifest["name"], "bubble_" + job.suffix);
    EXPECT_EQ(job.resolved.spec.name, "bubble_" + job.suffix);
    // The job's values, decoded from its index: the tied key sets both densities.
    const double density = std::array{100.0, 200.0, 400.0}[i / 4];
    EXPECT_EQ(job.resolved.spec.fluids[0].density, density);
    EXPECT_EQ(job.resolved.spec.fluids[1].density, density);
    EXPECT_EQ(job.resolved.spec.method.jump_condition,
              (i / 2) % 2 ? mlpgr::JumpCondition::low_viscosity : mlpgr::JumpCondition::high_viscosity);
    EXPECT_EQ(job.resolved.spec.spacing, i % 2 ? 0.0125 : 0.025);
    // Each job's manifest is a valid case by itself, resolving to the same hash.
    EXPECT_EQ(mlpgr::runner::load_case_text(job.manifest, "job.json").hash, job.resolved.hash);
  }
  EXPECT_EQ(suffixes.size(), jobs.size());
  EXPECT_EQ(hashes.size(), jobs.size());
  // The snapshot rule follows each job's own end time (the default is not frozen from the base).
  m["sweep"] = {{"time.end", {1.0, 2.0}}};
  const auto timed = mlpgr::runner::expand_sweep_text(m.dump(), "case.json");
  ASSERT_EQ(timed.size(), 2u);
  EXPECT_DOUBLE_EQ(timed[1].resolved.output.snapshot_interval, 0.02);
}

TEST(ManifestSweep, WithoutSweepOneJob) {
  mlpgr::runner::ResolvedCase base;
  const auto jobs = mlpgr::runner::expand_sweep_text(base_manifest().dump(), "case.json", {}, &base);
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].suffix, "");
  EXPECT_EQ(jobs[0].resolved.hash, base.hash);
  EXPECT_EQ(jobs[0].resolved.spec.name, "bubble");
}

// ---------------------------------------------------------------------------------------------
// The shipped cases

TEST(ManifestCases, EveryFileInCasesValidatesAndBuilds) {
  const fs::path dir = fs::path(MLPGR_SOURCE_DIR) / "cases";
  std::set<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".json") continue;
    SCOPED_TRACE(entry.path().string());
    names.insert(entry.path().stem().string());
    mlpgr::runner::ResolvedCase base;
    std::vector<mlpgr::runner::SweepJob> jobs;
    try {
      jobs = mlpgr::runner::expand_sweep(entry.path(), {}, &base);
    } catch (const ManifestError& e) {
      ADD_FAILURE() << e.what();
      continue;
    }
    EXPECT_EQ(base.spec.name, entry.path().stem().string());  // file named after its case
    const auto particles = mlpgr::build_particles(base.spec, mlpgr::dummy_layers_for(base.spec.method));
    EXPECT_GT(particles.size(), 0u);
    for (const auto& job : jobs) EXPECT_FALSE(job.resolved.hash.empty());
  }
  for (const char* required :
       {"two-layer-hydrostatic", "rayleigh-taylor", "rayleigh-taylor-linear", "square-droplet",
        "capillary-wave", "bubble-hysing-tc1", "hydrostatic-tank", "poiseuille-channel", "taylor-green"}) {
    EXPECT_TRUE(names.count(required)) << required;
  }
}

TEST(ManifestCases, PaperCaseParametersAsInValidationMd) {
  // Spot checks against ../shared/spec/validation.md.
  const fs::path dir = fs::path(MLPGR_SOURCE_DIR) / "cases";
  const auto bubble = mlpgr::runner::expand_sweep(dir / "bubble-hysing-tc1.json");
  ASSERT_EQ(bubble.size(), 4u);  // dx = 1/40, 1/60, 1/80 and the stretch 1/160
  EXPECT_EQ(mlpgr::lattice_intervals(bubble[2].resolved.spec), (std::array<int, 2>{80, 160}));
  EXPECT_EQ(mlpgr::lattice_intervals(bubble[3].resolved.spec), (std::array<int, 2>{160, 320}));
  const auto rt = mlpgr::runner::load_case(dir / "rayleigh-taylor.json");
  EXPECT_EQ(mlpgr::lattice_intervals(rt.spec), (std::array<int, 2>{60, 120}));
  EXPECT_NEAR(rt.spec.fluids[0].viscosity / rt.spec.fluids[0].density, 1.0 / 420.0, 1e-15);
  const auto cap = mlpgr::runner::expand_sweep(dir / "capillary-wave.json");
  EXPECT_EQ(cap.size(), 4u * 4u * 2u);  // 4 viscosities x 16/32/64/128 per wavelength x 2 jump conditions
  for (const auto& job : cap) EXPECT_EQ(job.resolved.spec.layout, mlpgr::ParticleLayout::conforming);
  const auto droplet = mlpgr::runner::expand_sweep(dir / "square-droplet.json");
  ASSERT_EQ(droplet.size(), 3u);
  EXPECT_EQ(mlpgr::lattice_intervals(droplet[0].resolved.spec)[0], 40);
  EXPECT_EQ(mlpgr::lattice_intervals(droplet[1].resolved.spec)[0], 60);
  EXPECT_EQ(mlpgr::lattice_intervals(droplet[2].resolved.spec)[0], 80);
}

// ---------------------------------------------------------------------------------------------
// Through the executable: <build>/tests/test_runner_manifest -> <build>/bin/mlpgr-runner

fs::path runner_executable() {
  return fs::canonical("/proc/self/exe").parent_path().parent_path() / "bin" / "mlpgr-runner";
}

struct ProcessResult {
  int code = -1;
  std::string output;  // stdout and stderr
};

ProcessResult run_in(const fs::path& dir, const std::string& args) {
  const std::string command =
      "cd '" + dir.string() + "' && '" + runner_executable().string() + "' " + args + " 2>&1";
  ProcessResult r;
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return r;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

class RunnerCli : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(fs::exists(runner_executable())) << runner_executable();
    dir_ = fs::temp_directory_path() / ("mlpgr-manifest-test-" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  void write(const std::string& name, const std::string& text) { std::ofstream(dir_ / name) << text; }
  std::set<std::string> listing() const {
    std::set<std::string> names;
    for (const auto& e : fs::recursive_directory_iterator(dir_))
      names.insert(e.path().lexically_relative(dir_).string());
    return names;
  }
  fs::path dir_;
};

TEST_F(RunnerCli, MalformedManifestsExitTwoAndCreateNothing) {
  int checked = 0;
  for (const Malformed& c : malformed_cases()) {
    // A few representative ones through the executable (each run costs a process start).
    const std::string what = c.what;
    if (what != "JSON: a value is missing" && what != "negative density" && what != "cirle for circle" &&
        what != "region outside the domain" && what != "bad --set path: not an index" &&
        what != "a fluid with no particles" && what != "unknown key at the root") {
      continue;
    }
    SCOPED_TRACE(c.what);
    json m = base_manifest();
    if (c.edit) c.edit(m);
    write("case.json", c.text ? std::string(c.text) : m.dump(2));
    std::string args = "validate case.json";
    for (const auto& s : c.sets) args += " --set '" + s + "'";
    const auto before = listing();
    const ProcessResult r = run_in(dir_, args);
    EXPECT_EQ(r.code, 2) << r.output;
    const std::string line = std::string("case.json: ") + (*c.pointer ? std::string(c.pointer) + ": " : "");
    EXPECT_NE(r.output.find(line), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(c.says), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("; nothing was run."), std::string::npos) << r.output;
    EXPECT_EQ(listing(), before);
    ++checked;
  }
  EXPECT_EQ(checked, 7);
}

TEST_F(RunnerCli, ValidPrintsTheResolvedCaseFromAnyDirectory) {
  // Run from a scratch directory: the schema is embedded, nothing under the source tree is read.
  write("case.json", base_manifest().dump());
  const std::string command = "cd '" + dir_.string() + "' && '" + runner_executable().string() +
                              "' validate case.json --set particles.spacing=0.0125 2>/dev/null";
  FILE* pipe = popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string out;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) out.append(buf.data(), n);
  const int status = pclose(pipe);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  const std::vector<std::string> sets = {"particles.spacing=0.0125"};
  const auto expected = mlpgr::runner::load_case_text(base_manifest().dump(), "case.json", sets);
  EXPECT_EQ(out, expected.json);  // stdout is exactly the resolved case, ready to be case.json
  EXPECT_EQ(listing(), (std::set<std::string>{"case.json"}));
  const ProcessResult r = run_in(dir_, "validate case.json");
  EXPECT_NE(r.output.find("hash " + mlpgr::runner::resolve_case(base_manifest(), "x").hash),
            std::string::npos)
      << r.output;
}

TEST_F(RunnerCli, MissingFileAndBadCommandLineExitTwo) {
  ProcessResult r = run_in(dir_, "validate nothing-here.json");
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("nothing-here.json: no such file"), std::string::npos) << r.output;
  r = run_in(dir_, "validate");
  EXPECT_EQ(r.code, 2) << r.output;
  r = run_in(dir_, "frobnicate");
  EXPECT_EQ(r.code, 2) << r.output;
  r = run_in(dir_, "--version");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("mlpgr-runner "), std::string::npos);
  r = run_in(dir_, "validate --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("--set"), std::string::npos);
  EXPECT_TRUE(listing().empty());
}

}  // namespace
