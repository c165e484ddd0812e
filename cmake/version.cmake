# Writes the version header OUT from IN with the source tree's present git commit (git describe
# --dirty). Included at configure time, and run as a script (cmake -P) at every build by the target
# mlpgr_version, so that a build after a commit records that commit: configure time alone kept the
# commit of the first cmake run in every later build's --version and in the files the runner writes.
# configure_file rewrites OUT only when its text changes, so an unchanged commit recompiles nothing.
# Inputs: MLPGR_VERSION_SOURCE (the source tree), MLPGR_VERSION_IN, MLPGR_VERSION_OUT, PROJECT_VERSION.
execute_process(COMMAND git describe --always --dirty --abbrev=12
                WORKING_DIRECTORY "${MLPGR_VERSION_SOURCE}"
                OUTPUT_VARIABLE MLPGR_GIT_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT MLPGR_GIT_COMMIT)
  set(MLPGR_GIT_COMMIT "unknown")
endif()
configure_file("${MLPGR_VERSION_IN}" "${MLPGR_VERSION_OUT}" @ONLY)
