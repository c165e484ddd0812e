#pragma once
/// SIGINT, SIGTERM and SIGUSR1 ask a run to stop (interfaces.md §1.1). The handler only records the
/// signal (../shared/style.md convention 7); the loop acts on it after a whole step. The handler
/// is installed with SA_RESETHAND, so a second identical signal (e.g. Ctrl-C twice) kills at once.
namespace mlpgr::runner {

/// Installs the handlers for SIGINT, SIGTERM and SIGUSR1.
void install_stop_handlers();

/// The first stop signal received since install_stop_handlers (0: none).
[[nodiscard]] int stop_signal();

/// "SIGINT", "SIGTERM", "SIGUSR1", or "signal N".
[[nodiscard]] const char* signal_name(int sig);

}  // namespace mlpgr::runner
