#pragma once
/// The C library's allocator, set for a time-stepping program (docs/performance.md, "Page faults").
///
/// Every step allocates and frees the same large blocks: the pressure matrix, the AMG hierarchy,
/// the Krylov vectors, the particle arrays of the working copy. glibc maps each block above its
/// mmap threshold (128 KiB, raised only as such blocks are freed) afresh and returns the top of
/// the heap to the system when more than 128 KiB is free there, so a step at N = 1e5 took about
/// 60 000 page faults (0.4 s of kernel time, 13 % of a 1-thread GMRES + AMG solve, and worse on 2
/// threads, whose first touches fault concurrently). keep_freed_memory() serves blocks up to 32 MiB
/// (glibc's largest threshold) from the heap, never trims it and grows it by 256 MiB at a time:
/// after the first steps the blocks come from memory already mapped. Peak memory is unchanged
/// (the heap holds what the largest step needed); the address space reserved grows by the padding.
/// A no-op where the C library is not glibc.
namespace mlpgr {

void keep_freed_memory();

}  // namespace mlpgr
