#include "mlpgr/memory.hpp"

#include <cstdlib>  // defines __GLIBC__ where the C library is glibc

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace mlpgr {

void keep_freed_memory() {
#if defined(__GLIBC__)
  mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024);  // the largest glibc accepts on 64-bit systems
  mallopt(M_TRIM_THRESHOLD, 1 << 30);           // keep up to 1 GiB free at the top of the heap
  mallopt(M_TOP_PAD, 256 * 1024 * 1024);
#endif
}

}  // namespace mlpgr
