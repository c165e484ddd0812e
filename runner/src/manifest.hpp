#pragma once
/// The case manifest (../shared/spec/interfaces.md §3): loading, `--set` overrides, validation against
/// the embedded docs/case.schema.json (valijson), physics checks, defaults, the case hash, the
/// conversion to the engine's CaseSpec, and sweep expansion.
///
/// Order of work for one manifest: parse (syntax errors carry line and column, duplicate keys are
/// errors) -> apply every --set in order -> schema validation (all errors) -> defaults filled in ->
/// physics checks on what is well-typed -> lattice checks (fill coverage, particles per fluid) when
/// everything else passed. All problems found are thrown together as one ManifestError.
#include <cstdint>
#include <filesystem>
#include <nlohmann/json_fwd.hpp>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mlpgr/case.hpp"
#include "mlpgr/errors.hpp"

namespace mlpgr::runner {

/// One problem of a manifest, located for the person reading it.
struct ManifestIssue {
  std::string where;    ///< JSON pointer ("/fluids/gas/density"; "" is the root), or "line L, column C"
  std::string message;  ///< what was expected, and what was found
};

/// Bad manifest: every problem found, each printed as `LABEL: WHERE: MESSAGE`, then
/// `N errors; nothing was run.` (../shared/style.md convention 5). main() maps it to exit code 2.
class ManifestError : public InputError {
 public:
  ManifestError(std::string label, std::vector<ManifestIssue> issues);
  [[nodiscard]] const std::string& label() const noexcept { return label_; }
  [[nodiscard]] const std::vector<ManifestIssue>& issues() const noexcept { return issues_; }

 private:
  std::string label_;
  std::vector<ManifestIssue> issues_;
};

/// The `output` block: when the runner writes snapshots and checkpoints.
struct OutputOptions {
  double snapshot_interval = 0.01;             ///< simulated time between snapshots
  double checkpoint_interval_wall = 600.0;     ///< wall-clock seconds between checkpoints; 0: off
  std::int64_t checkpoint_interval_steps = 0;  ///< steps between checkpoints; 0: off
  int keep_checkpoints = 3;
};

/// A validated case with every default filled in.
struct ResolvedCase {
  std::string json;  ///< the resolved manifest, indented, newline-terminated: what RUNDIR/case.json holds
  std::string hash;  ///< 16 hex digits: FNV-1a 64 of the compact dump (sorted keys) of the resolved manifest
  CaseSpec spec;
  OutputOptions output;
};

/// One job of a sweep.
struct SweepJob {
  std::string
      suffix;  ///< the swept values, e.g. "spacing-0.025_jump_condition-low-viscosity"; "" without a sweep
  std::string manifest;  ///< this job's manifest: no "sweep", the values set, name = case name + "_" + suffix
  ResolvedCase resolved;
};

/// The case schema (docs/case.schema.json), embedded at build time.
[[nodiscard]] std::string_view case_schema();

/// Reads a manifest file, applies the `KEY=VALUE` overrides in order, validates and resolves it.
/// A "sweep" is validated (every combination) and left out of the resolved case. Throws ManifestError.
[[nodiscard]] ResolvedCase load_case(const std::filesystem::path& file,
                                     std::span<const std::string> sets = {});

/// The same for manifest text; `label` names it in messages.
[[nodiscard]] ResolvedCase load_case_text(std::string_view text, const std::string& label,
                                          std::span<const std::string> sets = {});

/// The jobs of a manifest's sweep: the cartesian product of the swept values, sweep keys in sorted
/// order, the last key varying fastest, values in their listed order; each job validated. Without a
/// sweep: one job with an empty suffix and the manifest's own name. If `base` is given, it receives
/// the resolved case of the manifest itself (what load_case returns). Throws ManifestError.
[[nodiscard]] std::vector<SweepJob> expand_sweep(const std::filesystem::path& file,
                                                 std::span<const std::string> sets = {},
                                                 ResolvedCase* base = nullptr);
[[nodiscard]] std::vector<SweepJob> expand_sweep_text(std::string_view text, const std::string& label,
                                                      std::span<const std::string> sets = {},
                                                      ResolvedCase* base = nullptr);

// Building blocks, also used by the tests.

/// Parses manifest text. Syntax errors and duplicate keys throw ManifestError (line and column).
[[nodiscard]] nlohmann::json parse_manifest(std::string_view text, const std::string& label);

/// Applies one `KEY=VALUE` override: KEY is a dotted path (array elements by index), VALUE is parsed
/// as JSON if it parses, else taken as a string; missing intermediate objects are created.
/// Throws ManifestError on a malformed assignment or a path that runs into a non-container.
void apply_set(nlohmann::json& manifest, std::string_view assignment, const std::string& label);

/// Schema problems of a manifest (valijson against case_schema()), as located messages.
[[nodiscard]] std::vector<ManifestIssue> schema_issues(const nlohmann::json& manifest);

/// Validates and resolves a parsed manifest (the steps after the overrides). Throws ManifestError.
[[nodiscard]] ResolvedCase resolve_case(const nlohmann::json& manifest, const std::string& label);

/// A key added to the resolved case after run directories were first written, with the value that
/// gives the behaviour of the versions before it: "method.position_update" = "first-order".
struct LegacyKey {
  std::string_view path;   ///< dotted, as in --set
  std::string_view value;  ///< the value, as JSON text ("\"first-order\"", "1")
};
[[nodiscard]] std::span<const LegacyKey> legacy_keys();

/// Whether the object members along a dotted path ("method.position_update") all exist in doc.
[[nodiscard]] bool has_dotted_path(const nlohmann::json& doc, std::string_view dotted);

/// Adds to a resolved case.json of an earlier version each legacy key it lacks, with its legacy
/// value, so that the run goes on as it began; returns the dotted paths added.
std::vector<std::string> add_legacy_keys(nlohmann::json& resolved);

/// FNV-1a 64 of the compact dump, as 16 lowercase hex digits. Legacy keys at their legacy values
/// are left out, so a case.json written before a key existed keeps its hash.
[[nodiscard]] std::string case_hash(const nlohmann::json& resolved);

}  // namespace mlpgr::runner
