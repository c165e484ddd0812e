// The run directory: atomic text files, status.json, history.csv, log.txt (interfaces.md §4).
#include "run_dir.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "mlpgr/errors.hpp"
#include "store.hpp"

namespace mlpgr::runner {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

[[noreturn]] void fail_errno(const std::string& what, const fs::path& path) {
  throw std::runtime_error(what + " " + path.string() + ": " + std::strerror(errno));
}

void fsync_directory(const fs::path& dir) {
  const int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;  // best effort: the rename itself is already atomic
  (void)::fsync(fd);
  ::close(fd);
}

}  // namespace

void write_file_atomic(const fs::path& path, std::string_view text) {
  const fs::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail_errno("cannot create", tmp);
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int saved = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      errno = saved;
      fail_errno("cannot write", tmp);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const int saved = errno;
    ::unlink(tmp.c_str());
    errno = saved;
    fail_errno("cannot flush", tmp);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int saved = errno;
    ::unlink(tmp.c_str());
    errno = saved;
    fail_errno("cannot rename to", path);
  }
  fsync_directory(path.parent_path());
}

std::string read_text_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string() + ": cannot be read");
  std::ostringstream s;
  s << in.rdbuf();
  if (in.bad()) throw InputError(path.string() + ": read error");
  return s.str();
}

std::string safe_file_name(const std::string& s) {
  std::string out;
  for (char c : s) {
    const bool ok =
        std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-' || c == '+';
    out += ok ? c : '_';
  }
  if (out.empty() || out[0] == '.') out.insert(out.begin(), 'j');
  return out;
}

std::string format_double(double v) {
  std::array<char, 32> buf{};
  const auto r = std::to_chars(buf.data(), buf.data() + buf.size(), v);
  return std::string(buf.data(), r.ptr);
}

std::string host_name() {
  std::array<char, 256> buf{};
  if (::gethostname(buf.data(), buf.size() - 1) != 0) return "unknown";
  return buf.data();
}

std::string now_iso8601() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  ::localtime_r(&t, &tm);
  std::array<char, 40> buf{};
  std::strftime(buf.data(), buf.size(), "%Y-%m-%dT%H:%M:%S%z", &tm);
  return buf.data();
}

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--";
  const auto s = static_cast<long long>(std::llround(seconds));
  std::array<char, 40> buf{};
  std::snprintf(buf.data(), buf.size(), "%lld:%02lld:%02lld", s / 3600, (s / 60) % 60, s % 60);
  return buf.data();
}

fs::path RunPaths::snapshots() const { return root / std::string(store::snapshots_dir); }
fs::path RunPaths::checkpoints() const { return root / std::string(store::checkpoints_dir); }

// ---------------------------------------------------------------------------------------------
// status.json

json RunStatus::to_json() const {
  json j;
  j["case"] = case_name;
  j["case_hash"] = case_hash;
  j["state"] = state;
  j["time"] = time;
  j["t_end"] = t_end;
  j["step"] = step;
  j["last_checkpoint"] = last_checkpoint.empty() ? json(nullptr) : json(last_checkpoint);
  j["wall_time"] = wall_time;
  j["message"] = message;
  j["steps_per_second"] = steps_per_second;
  j["eta_s"] = eta_s < 0 ? json(nullptr) : json(eta_s);
  j["threads"] = threads;
  j["pid"] = pid;
  j["host"] = host;
  j["updated"] = updated;
  return j;
}

RunStatus RunStatus::from_json(const json& j, const std::string& label) {
  try {
    RunStatus s;
    s.case_name = j.at("case").get<std::string>();
    s.case_hash = j.at("case_hash").get<std::string>();
    s.state = j.at("state").get<std::string>();
    s.time = j.at("time").get<double>();
    s.t_end = j.at("t_end").get<double>();
    s.step = j.at("step").get<std::int64_t>();
    if (!j.at("last_checkpoint").is_null()) s.last_checkpoint = j.at("last_checkpoint").get<std::string>();
    s.wall_time = j.at("wall_time").get<double>();
    s.message = j.value("message", std::string());
    s.steps_per_second = j.value("steps_per_second", 0.0);
    if (j.contains("eta_s") && !j.at("eta_s").is_null()) s.eta_s = j.at("eta_s").get<double>();
    s.threads = j.value("threads", 0);
    s.pid = j.value("pid", 0L);
    s.host = j.value("host", std::string());
    s.updated = j.value("updated", std::string());
    return s;
  } catch (const json::exception& e) {
    throw InputError(label + ": not a valid status file (" + e.what() + ")");
  }
}

void write_status(const RunPaths& paths, RunStatus status) {
  status.updated = now_iso8601();
  write_file_atomic(paths.status_json(), status.to_json().dump(2) + "\n");
}

std::optional<RunStatus> read_status(const RunPaths& paths) {
  const fs::path file = paths.status_json();
  std::error_code ec;
  if (!fs::exists(file, ec)) return std::nullopt;
  const std::string text = read_text_file(file);
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw InputError(file.string() + ": not valid JSON (" + e.what() + ")");
  }
  return RunStatus::from_json(j, file.string());
}

// ---------------------------------------------------------------------------------------------
// history.csv

const std::vector<std::string>& history_wall_clock_columns() {
  // Appended after the first six (interfaces.md allows new columns, not renamed ones).
  static const std::vector<std::string> names = {"wall_s",  "t_neighbours", "t_viscous",   "t_assembly",
                                                 "t_solve", "t_correction", "t_interface", "t_io",
                                                 "t_other", "t_step",       "t_mls"};
  return names;
}

std::string history_header(const std::vector<std::string>& fluids) {
  std::string h = "step,time,dt,max_speed,kinetic_energy";
  for (const auto& f : fluids) h += ",area_" + f;
  h += ",solver_iterations,solver_residual";
  for (const auto& c : history_wall_clock_columns()) h += "," + c;
  return h;
}

History::History(const fs::path& path, const std::vector<std::string>& fluids, std::int64_t keep_through_step,
                 std::vector<std::string>& warnings)
    : path_(path) {
  const std::string header = history_header(fluids);
  std::error_code ec;
  std::string kept = header + "\n";
  if (fs::exists(path, ec)) {
    const std::string text = read_text_file(path);
    std::istringstream in(text);
    std::string line;
    bool first = true;
    bool dropped = false;
    std::string padding;  // empty cells for the columns an older runner did not write
    while (std::getline(in, line)) {
      if (first) {
        first = false;
        if (line.size() < header.size() && header.compare(0, line.size(), line) == 0 &&
            header[line.size()] == ',') {
          // Written by an older runner with fewer timing columns: its rows are kept, the new
          // columns left empty.
          padding.assign(static_cast<std::size_t>(std::count(
                             header.begin() + static_cast<std::ptrdiff_t>(line.size()), header.end(), ',')),
                         ',');
          dropped = true;  // rewrite with the new header
        } else if (line != header) {
          warnings.push_back(path.string() + ": unexpected header, replaced");
        }
        continue;
      }
      if (!padding.empty() && !line.empty()) line += padding;
      // A row is kept when it is whole (it ended with a newline and has every column) and its step
      // is not beyond the checkpoint.
      const bool whole = !in.eof() || (!text.empty() && text.back() == '\n');
      std::int64_t step = -1;
      const auto r = std::from_chars(line.data(), line.data() + line.size(), step);
      const bool parsed = r.ec == std::errc() && r.ptr != line.data() && *r.ptr == ',';
      const auto commas = std::count(line.begin(), line.end(), ',');
      const auto expected = std::count(header.begin(), header.end(), ',');
      if (!whole || !parsed || commas != expected || step > keep_through_step || step <= last_step_) {
        dropped = true;
        continue;
      }
      kept += line + "\n";
      last_step_ = step;
    }
    if (dropped || first) write_file_atomic(path, kept);
  } else {
    write_file_atomic(path, kept);
  }
  if (last_step_ < keep_through_step) {
    warnings.push_back(path.string() + ": the rows after step " + std::to_string(last_step_) +
                       " up to step " + std::to_string(keep_through_step) +
                       " are missing; the history has a gap there");
  }
  out_.open(path, std::ios::app | std::ios::binary);
  if (!out_) throw std::runtime_error("cannot open " + path.string() + " for appending");
}

void History::append(const HistoryRow& row) {
  std::string line = std::to_string(row.step);
  auto add = [&line](double v) {
    line += ',';
    line += format_double(v);
  };
  add(row.time);
  add(row.dt);
  add(row.max_speed);
  add(row.kinetic_energy);
  for (double a : row.area) add(a);
  line += ',' + std::to_string(row.solver_iterations);
  add(row.solver_residual);
  add(row.wall_s);
  add(row.t_neighbours);
  add(row.t_viscous);
  add(row.t_assembly);
  add(row.t_solve);
  add(row.t_correction);
  add(row.t_interface);
  add(row.t_io);
  add(row.t_other);
  add(row.t_step);
  add(row.t_mls);
  line += '\n';
  out_ << line;
  out_.flush();
  if (!out_) throw std::runtime_error("cannot append to " + path_.string());
  last_step_ = row.step;
}

// ---------------------------------------------------------------------------------------------
// log.txt

void Log::open(const fs::path& file) {
  file_.open(file, std::ios::app | std::ios::binary);
  if (!file_) throw std::runtime_error("cannot open " + file.string() + " for appending");
  for (const auto& line : pending_) file_ << line << '\n';
  pending_.clear();
  file_.flush();
}

void Log::to_file(const std::string& line) {
  if (file_.is_open()) {
    file_ << line << '\n';
    file_.flush();
  } else {
    pending_.push_back(line);
  }
}

void Log::to_stderr(const std::string& line) {
  if (live_shown_) {
    std::cerr << "\r\033[K";
    live_shown_ = false;
  }
  std::cerr << line << '\n' << std::flush;
}

void Log::info(const std::string& line) {
  to_file(line);
  if (!quiet_) to_stderr(line);
}

void Log::warning(const std::string& line) { info("warning: " + line); }

void Log::error(const std::string& line) {
  to_file(line);
  to_stderr(line);
}

void Log::file_only(const std::string& line) { to_file(line); }

void Log::live(const std::string& line) {
  if (quiet_) return;
  std::cerr << '\r' << line << "\033[K" << std::flush;
  live_shown_ = true;
}

void Log::end_live() {
  if (live_shown_) {
    std::cerr << '\n' << std::flush;
    live_shown_ = false;
  }
}

}  // namespace mlpgr::runner
