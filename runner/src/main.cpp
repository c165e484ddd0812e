// mlpgr-runner: runs case manifests (../shared/spec/interfaces.md §1.1). Only main() maps exceptions to
// exit codes (§2).
#include <CLI/CLI.hpp>
#include <exception>
#include <iostream>

#include "mlpgr/errors.hpp"
#include "mlpgr/version.hpp"

int main(int argc, char** argv) {
  CLI::App app{"mlpgr-runner: validates and runs mlpgr case manifests, resumes and queues runs", "mlpgr-runner"};
  app.set_version_flag("--version", std::string("mlpgr-runner ") + mlpgr::version + " (git " + mlpgr::git_commit + ")");
  app.require_subcommand(0, 1);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    if (app.get_subcommands().empty()) {
      std::cout << app.help();
      return 0;
    }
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
  return 0;
}
