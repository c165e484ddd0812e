#pragma once
// Subcommands of mlpgr-postproc that write files or read CSV files: vtk, compare, growth, plot.
#include <CLI/CLI.hpp>
#include <functional>

/// Adds the subcommands; the chosen one's work is stored in `action`, run by main() inside its
/// exception-to-exit-code mapping.
void add_file_commands(CLI::App& app, std::function<void()>& action);
