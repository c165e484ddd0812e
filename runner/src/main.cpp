// mlpgr-runner: runs case manifests (../shared/spec/interfaces.md §1.1). Only main() maps exceptions to
// exit codes (§2). Each subcommand is one add_<name>() that declares its options and returns the
// action to run after parsing; add a subcommand by writing one more and listing it in main().
#include <CLI/CLI.hpp>
#include <exception>
#include <functional>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "manifest.hpp"
#include "mlpgr/case.hpp"
#include "mlpgr/errors.hpp"
#include "mlpgr/version.hpp"

namespace {

using Action = std::function<int()>;

struct Subcommand {
  CLI::App* app = nullptr;
  Action action;
};

/// `validate CASE.json [--set KEY=VALUE]...`: schema and physics checks only. Prints the resolved
/// case JSON on stdout (exactly what a run writes as RUNDIR/case.json) and a summary on stderr: the
/// case hash, the particle counts and, for a sweep, every job.
Subcommand add_validate(CLI::App& app) {
  struct Args {
    std::string file;
    std::vector<std::string> sets;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "validate", "Check a case manifest (schema and physics) and print the resolved case");
  sub->add_option("case", args->file, "Case manifest (JSON, format mlpgr-case-1)")->required();
  sub->add_option("--set", args->sets,
                  "Override a value by its dotted path, KEY=VALUE (VALUE is JSON or a string); repeatable")
      ->type_name("KEY=VALUE")
      ->allow_extra_args(false);
  return {sub, [args]() {
            mlpgr::runner::ResolvedCase base;
            const auto jobs = mlpgr::runner::expand_sweep(args->file, args->sets, &base);
            std::cout << base.json << std::flush;
            const mlpgr::ParticleSet particles =
                mlpgr::build_particles(base.spec, mlpgr::dummy_layers_for(base.spec.method));
            std::size_t counts[3] = {0, 0, 0};
            for (mlpgr::Kind k : particles.kind) ++counts[static_cast<int>(k)];
            std::cerr << args->file << ": valid; case " << base.spec.name << ", hash " << base.hash << "; "
                      << counts[0] << " fluid, " << counts[1] << " wall, " << counts[2]
                      << " dummy particles\n";
            if (jobs.size() > 1 || !jobs.front().suffix.empty()) {
              std::cerr << "sweep: " << jobs.size() << " jobs\n";
              for (const auto& job : jobs)
                std::cerr << "  " << job.resolved.spec.name << "  hash " << job.resolved.hash << "\n";
            }
            return 0;
          }};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"mlpgr-runner: validates and runs mlpgr case manifests, resumes and queues runs",
               "mlpgr-runner"};
  app.set_version_flag("--version",
                       std::string("mlpgr-runner ") + mlpgr::version + " (git " + mlpgr::git_commit + ")");
  app.require_subcommand(0, 1);
  const std::vector<Subcommand> subcommands = {add_validate(app)};
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    for (const Subcommand& s : subcommands) {
      if (s.app->parsed()) return s.action();
    }
    std::cout << app.help();
    return 0;
  } catch (const mlpgr::runner::ManifestError& e) {
    std::cerr << e.what() << "\n";
    return 2;
  } catch (const mlpgr::InputError& e) {
    std::cerr << "mlpgr-runner: " << e.what() << "\n";
    return 2;
  } catch (const mlpgr::NumericalError& e) {
    std::cerr << "mlpgr-runner: numerical failure: " << e.what() << "\n";
    return 3;
  } catch (const std::exception& e) {
    std::cerr << "mlpgr-runner: internal error (a bug, please report it): " << e.what() << "\n";
    return 1;
  }
}
