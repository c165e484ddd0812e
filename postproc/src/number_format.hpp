#pragma once
// Numbers in mlpgr-postproc's CSV and JSON output: the shortest decimal text that reads back as the same
// double (std::to_chars), so output is exact and still short (0.2, not 0.20000000000000001).
#include <charconv>
#include <locale>
#include <sstream>

namespace mlpgr::postproc {

/// A num_put facet that writes doubles with std::to_chars' shortest round-trip form.
class ShortestNumPut : public std::num_put<char> {
 protected:
  iter_type do_put(iter_type out, std::ios_base&, char, double v) const override {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    for (const char* p = buf; p != r.ptr; ++p) *out++ = *p;
    return out;
  }
};

/// A string stream whose doubles are written exactly and shortest.
inline std::ostringstream number_stream() {
  std::ostringstream os;
  os.imbue(std::locale(os.getloc(), new ShortestNumPut));
  return os;
}

}  // namespace mlpgr::postproc
