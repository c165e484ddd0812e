// Lock files with O_EXCL creation, flock() holding and stale-holder detection (see lock.hpp).
#include "lock.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <utility>
#include <vector>

#include "mlpgr/errors.hpp"
#include "run_dir.hpp"

namespace mlpgr::runner {

namespace fs = std::filesystem;
using nlohmann::json;

std::string LockHolder::describe() const {
  std::string s = "pid " + std::to_string(pid) + " on host " + (host.empty() ? "?" : host);
  std::string details = program;
  if (!started.empty()) details += (details.empty() ? "" : ", ") + std::string("since ") + started;
  if (!details.empty()) s += " (" + details + ")";
  return s;
}

std::optional<unsigned long long> process_start_ticks(long pid) {
  if (pid <= 0) return std::nullopt;
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  if (!in) return std::nullopt;
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // pid (comm) state ppid ... : comm may hold spaces and parentheses, so split after the last ')'.
  const auto close = text.rfind(')');
  if (close == std::string::npos) return std::nullopt;
  std::istringstream rest(text.substr(close + 1));
  std::vector<std::string> fields;
  std::string f;
  while (rest >> f) fields.push_back(f);
  // fields[0] is field 3 (state), so field 22 (starttime) is fields[19].
  if (fields.size() < 20) return std::nullopt;
  if (fields[0] == "Z" || fields[0] == "X") return std::nullopt;  // exited, not yet reaped
  try {
    return std::stoull(fields[19]);
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

namespace {

std::optional<LockHolder> parse_holder(const std::string& text) {
  try {
    const json j = json::parse(text);
    LockHolder h;
    h.pid = j.at("pid").get<long>();
    h.host = j.at("host").get<std::string>();
    h.started = j.value("started", std::string());
    h.start_ticks = j.value("start_ticks", 0ULL);
    h.program = j.value("program", std::string());
    return h;
  } catch (const json::exception&) {
    return std::nullopt;
  }
}

std::string read_fd(int fd) {
  std::string text;
  char buf[4096];
  off_t off = 0;
  for (;;) {
    const ssize_t n = ::pread(fd, buf, sizeof buf, off);
    if (n <= 0) break;
    text.append(buf, static_cast<std::size_t>(n));
    off += n;
  }
  return text;
}

// Whether the holder named in a lock is alive, judged from its pid (the flock aside).
LockInspection judge(const std::string& text, double age_seconds) {
  LockInspection r;
  const auto holder = parse_holder(text);
  if (!holder) {
    r.readable = false;
    // A lock being written right now is briefly empty; an old unreadable one is debris.
    r.alive = age_seconds < 10.0;
    r.why = r.alive ? "the lock file is being written" : "the lock file is unreadable";
    return r;
  }
  r.holder = *holder;
  if (holder->host != host_name()) {
    r.alive = true;
    r.why = "it runs on another host, which cannot be checked from here";
    return r;
  }
  const auto ticks = process_start_ticks(holder->pid);
  if (!ticks) {
    r.why = "process " + std::to_string(holder->pid) + " is not running";
  } else if (holder->start_ticks != 0 && *ticks != holder->start_ticks) {
    r.why = "process " + std::to_string(holder->pid) + " is another program that reuses the pid";
  } else {
    r.alive = true;
    r.why = "process " + std::to_string(holder->pid) + " is running";
  }
  return r;
}

double age_of(const fs::path& file) {
  struct stat st {};
  if (::stat(file.c_str(), &st) != 0) return 0.0;
  return static_cast<double>(::time(nullptr) - st.st_mtime);
}

std::string holder_text(const std::string& program) {
  json j;
  j["pid"] = static_cast<long>(::getpid());
  j["host"] = host_name();
  j["started"] = now_iso8601();
  j["start_ticks"] = process_start_ticks(::getpid()).value_or(0ULL);
  j["program"] = program;
  return j.dump() + "\n";
}

void write_holder(int fd, const std::string& text, const fs::path& file) {
  if (::ftruncate(fd, 0) != 0 ||
      ::pwrite(fd, text.data(), text.size(), 0) != static_cast<ssize_t>(text.size()) || ::fsync(fd) != 0) {
    throw std::runtime_error("cannot write the lock file " + file.string() + ": " + std::strerror(errno));
  }
}

bool same_inode(int fd, const fs::path& file) {
  struct stat a {
  }, b{};
  if (::fstat(fd, &a) != 0 || ::stat(file.c_str(), &b) != 0) return false;
  return a.st_dev == b.st_dev && a.st_ino == b.st_ino;
}

}  // namespace

std::optional<LockInspection> inspect_lock(const fs::path& file) {
  const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  const std::string text = read_fd(fd);
  LockInspection r = judge(text, age_of(file));
  if (!r.alive && ::flock(fd, LOCK_SH | LOCK_NB) != 0 && errno == EWOULDBLOCK) {
    r.alive = true;
    r.why = "another process holds it";
  }
  ::close(fd);
  return r;
}

FileLock FileLock::acquire(const fs::path& file, const std::string& what, const std::string& program) {
  const std::string mine = holder_text(program);
  for (int attempt = 0; attempt < 20; ++attempt) {
    int fd = ::open(file.c_str(), O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd >= 0) {
      if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {  // someone took over our fresh file: cannot happen
        ::close(fd);                              // unless it was judged stale; try again
        continue;
      }
      FileLock lock;
      lock.file_ = file;
      lock.fd_ = fd;
      write_holder(fd, mine, file);
      return lock;
    }
    if (errno != EEXIST) {
      throw InputError("cannot create the lock file " + file.string() + ": " + std::strerror(errno));
    }
    fd = ::open(file.c_str(), O_RDWR | O_CLOEXEC);
    if (fd < 0) continue;  // released meanwhile: try to create it again
    const std::string text = read_fd(fd);
    if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
      ::close(fd);
      const auto holder = parse_holder(text);
      throw InputError(what + " is in use by " +
                       (holder ? holder->describe() : std::string("another process")) + " (lock file " +
                       file.string() + ")");
    }
    if (!same_inode(fd, file)) {  // the holder released (removed) it between our open and flock
      ::close(fd);
      continue;
    }
    const LockInspection seen = judge(text, age_of(file));
    if (seen.alive) {
      ::close(fd);
      throw InputError(what + " is in use by " +
                       (seen.readable ? seen.holder.describe() : std::string("another process")) +
                       " (lock file " + file.string() + "; " + seen.why + ")");
    }
    FileLock lock;
    lock.file_ = file;
    lock.fd_ = fd;
    write_holder(fd, mine, file);
    lock.takeover_ = "took over the stale lock " + file.string() + " of " +
                     (seen.readable ? seen.holder.describe() : std::string("an unknown process")) + ": " +
                     seen.why;
    return lock;
  }
  throw InputError("cannot take the lock file " + file.string() + ": it keeps changing");
}

FileLock::FileLock(FileLock&& other) noexcept
    : file_(std::move(other.file_)),
      fd_(std::exchange(other.fd_, -1)),
      takeover_(std::move(other.takeover_)) {}

FileLock& FileLock::operator=(FileLock&& other) noexcept {
  if (this != &other) {
    release();
    file_ = std::move(other.file_);
    fd_ = std::exchange(other.fd_, -1);
    takeover_ = std::move(other.takeover_);
  }
  return *this;
}

FileLock::~FileLock() { release(); }

void FileLock::release() noexcept {
  if (fd_ < 0) return;
  // Remove first, then drop the flock: a runner waiting on the old file sees it is gone and retries.
  if (same_inode(fd_, file_)) ::unlink(file_.c_str());
  ::close(fd_);
  fd_ = -1;
}

}  // namespace mlpgr::runner
