#pragma once
/// The lock file that keeps two runners out of one run directory (or two queue runners out of one
/// queue). The file holds who took it (pid, host, process start time, program) as JSON.
///
/// Taking it: the file is created with O_EXCL and then held with flock() for the holder's lifetime.
/// If it exists, its holder is alive when the flock is held by someone else, or when the pid named
/// in it runs on this host with the same process start time (a reused pid is not a holder), or when
/// it names another host (that cannot be checked from here). Otherwise the lock is stale (its
/// process died without releasing it, e.g. after SIGKILL) and is taken over, which the caller is
/// told about. The flock makes takeovers race-free: two runners can never both win.
#include <filesystem>
#include <optional>
#include <string>

namespace mlpgr::runner {

struct LockHolder {
  long pid = 0;
  std::string host;
  std::string started;                 ///< ISO 8601 time the lock was taken
  unsigned long long start_ticks = 0;  ///< the holder's process start time (/proc/<pid>/stat field 22)
  std::string program;                 ///< e.g. "mlpgr-runner run"

  /// "pid 1234 on host h (mlpgr-runner run, since 2026-...)"
  [[nodiscard]] std::string describe() const;
};

/// The holder named in a lock file and whether it is alive (see above). nullopt if there is no file.
struct LockInspection {
  LockHolder holder;
  bool readable = true;  ///< false when the file does not parse (then `holder` is empty)
  bool alive = false;
  std::string why;  ///< why it counts as alive or stale, for messages
};
[[nodiscard]] std::optional<LockInspection> inspect_lock(const std::filesystem::path& file);

/// Start time of a process of this host in clock ticks since boot, nullopt if it does not exist
/// (or is a zombie).
[[nodiscard]] std::optional<unsigned long long> process_start_ticks(long pid);

class FileLock {
 public:
  /// Takes the lock `file` for `program`. Throws InputError when a live holder has it: "<what> is in
  /// use by <holder>". After taking over a stale lock, takeover_message() says whose it was.
  static FileLock acquire(const std::filesystem::path& file, const std::string& what,
                          const std::string& program);

  FileLock() = default;
  FileLock(FileLock&& other) noexcept;
  FileLock& operator=(FileLock&& other) noexcept;
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;
  ~FileLock();

  /// Removes the file and drops the flock (also done by the destructor).
  void release() noexcept;
  [[nodiscard]] bool held() const { return fd_ >= 0; }
  [[nodiscard]] const std::string& takeover_message() const { return takeover_; }

 private:
  std::filesystem::path file_;
  int fd_ = -1;
  std::string takeover_;
};

}  // namespace mlpgr::runner
