// libFuzzer target for the manifest loader (issue 4): any text must either resolve into a case or be
// rejected with a ManifestError; anything else (a crash, a sanitizer report, another exception, a
// hang, a huge allocation) is a finding. Built with -DMLPGR_FUZZ=ON and clang; run by scripts/fuzz.sh.
//
// The first byte picks how the text is fed in: plain, or as a manifest followed by `--set`
// assignments (one per line after a line "--set"), so the override parser is fuzzed too.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <string_view>
#include <vector>

#include "manifest.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string_view text(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> sets;
  if (const auto split = text.find("\n--set\n"); split != std::string_view::npos) {
    std::string_view rest = text.substr(split + 7);
    text = text.substr(0, split);
    while (!rest.empty() && sets.size() < 8) {
      const auto nl = rest.find('\n');
      sets.emplace_back(rest.substr(0, nl));
      rest = nl == std::string_view::npos ? std::string_view() : rest.substr(nl + 1);
    }
  }
  try {
    mlpgr::runner::ResolvedCase base;
    const auto jobs = mlpgr::runner::expand_sweep_text(text, "fuzz.json", sets, &base);
    if (jobs.empty() || base.hash.size() != 16) std::abort();
  } catch (const mlpgr::runner::ManifestError&) {
    // The expected rejection.
  } catch (const std::exception& e) {
    std::fprintf(stderr, "manifest loader threw something other than ManifestError: %s\n", e.what());
    std::abort();
  }
  return 0;
}
