#include "store.hpp"

#include <fcntl.h>
#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <set>
#include <system_error>
#include <utility>

#include "mlpgr/version.hpp"

namespace mlpgr::store {

namespace fs = std::filesystem;

static_assert(sizeof(Vec2) == 2 * sizeof(double), "Vec2 must be two packed doubles to be written as (N x 2)");
static_assert(sizeof(Kind) == 1, "Kind is stored as uint8");

namespace {

// Rows per chunk: 65536 rows of (x, y) doubles is a 1 MiB chunk, HDF5's default chunk-cache size.
constexpr hsize_t max_chunk_rows = 65536;

// Rows per chunk for a dataset of `rows` rows: at most max_chunk_rows, and the chunks of equal size, since
// HDF5 stores a partial last chunk at full size.
hsize_t chunk_rows(hsize_t rows) {
  if (rows == 0) return 1;
  const hsize_t chunks = (rows + max_chunk_rows - 1) / max_chunk_rows;
  return (rows + chunks - 1) / chunks;
}

// The standard per-particle datasets of a snapshot (interfaces.md §4); extra fields may not reuse them.
const std::set<std::string, std::less<>> snapshot_datasets = {"position", "velocity",  "pressure", "phase",
                                                              "kind",     "interface", "id"};

constexpr const char* kind_codes = "0 = fluid, 1 = wall, 2 = dummy";
constexpr const char* flag_bits = "bit 0 (value 1) = interface particle";

std::function<void(std::string_view)>& write_hook() {
  static std::function<void(std::string_view)> hook;
  return hook;
}

void stage(std::string_view name) {
  if (const auto& hook = write_hook()) hook(name);
}

// HDF5 prints its error stack to stderr by default; the store turns errors into exceptions instead, so
// every entry point switches the printing off for the process. It is not restored afterwards: HDF5
// 1.10.8 leaks a little when an object header fails its checksum, and at exit it then prints "infinite
// loop closing library" unless printing is off.
void silence_hdf5() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

herr_t collect_error(unsigned /*n*/, const H5E_error2_t* err, void* data) {
  auto* out = static_cast<std::vector<std::string>*>(data);
  if (err->desc != nullptr && err->desc[0] != '\0') {
    std::string desc = err->desc;
    if (std::find(out->begin(), out->end(), desc) == out->end()) out->push_back(std::move(desc));
  }
  return 0;
}

// The current HDF5 error stack, most specific message first (e.g. "data error detected by Fletcher32
// checksum", "truncated file: eof = ...").
std::string hdf5_error_text() {
  std::vector<std::string> messages;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, collect_error, &messages);
  H5Eclear2(H5E_DEFAULT);
  if (messages.empty()) return "HDF5 error";
  std::string text;
  const std::size_t shown = std::min<std::size_t>(messages.size(), 3);
  for (std::size_t i = 0; i < shown; ++i) {
    if (i > 0) text += "; ";
    text += messages[i];
  }
  return text;
}

// Owns one HDF5 identifier and closes it with Close.
template <herr_t (*Close)(hid_t)>
class Handle {
 public:
  Handle() = default;
  explicit Handle(hid_t id) : id_(id) {}
  ~Handle() { reset(); }
  Handle(Handle&& other) noexcept : id_(std::exchange(other.id_, H5I_INVALID_HID)) {}
  Handle& operator=(Handle&& other) noexcept {
    if (this != &other) {
      reset();
      id_ = std::exchange(other.id_, H5I_INVALID_HID);
    }
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;

  [[nodiscard]] hid_t get() const { return id_; }
  void reset() {
    if (id_ >= 0) Close(id_);
    id_ = H5I_INVALID_HID;
  }
  /// Closes now and reports the result (a failed close of a file means its data did not reach it).
  herr_t close() {
    const herr_t status = id_ >= 0 ? Close(id_) : 0;
    id_ = H5I_INVALID_HID;
    return status;
  }

 private:
  hid_t id_ = H5I_INVALID_HID;
};

using FileHandle = Handle<H5Fclose>;
using DatasetHandle = Handle<H5Dclose>;
using SpaceHandle = Handle<H5Sclose>;
using PlistHandle = Handle<H5Pclose>;
using AttrHandle = Handle<H5Aclose>;
using TypeHandle = Handle<H5Tclose>;

hid_t mem_type(const double*) { return H5T_NATIVE_DOUBLE; }
hid_t mem_type(const std::int64_t*) { return H5T_NATIVE_INT64; }
hid_t mem_type(const std::uint8_t*) { return H5T_NATIVE_UINT8; }
hid_t file_type(const double*) { return H5T_IEEE_F64LE; }
hid_t file_type(const std::int64_t*) { return H5T_STD_I64LE; }
hid_t file_type(const std::uint8_t*) { return H5T_STD_U8LE; }
const char* file_type_name(const double*) { return "IEEE F64LE"; }
const char* file_type_name(const std::int64_t*) { return "STD I64LE"; }
const char* file_type_name(const std::uint8_t*) { return "STD U8LE"; }

// A fixed-length UTF-8 string type of the string's length (at least 1: HDF5 has no empty strings),
// NUL-padded, so the attribute holds exactly the string's bytes.
TypeHandle string_type(std::size_t length) {
  TypeHandle type(H5Tcopy(H5T_C_S1));
  if (type.get() < 0) return type;
  if (H5Tset_size(type.get(), std::max<std::size_t>(length, 1)) < 0 ||
      H5Tset_strpad(type.get(), H5T_STR_NULLPAD) < 0 || H5Tset_cset(type.get(), H5T_CSET_UTF8) < 0) {
    return TypeHandle();
  }
  return type;
}

void fsync_path(const fs::path& path, bool directory, const fs::path& named) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | (directory ? O_DIRECTORY : 0));
  if (fd < 0) {
    throw WriteError(named.string() + ": cannot open " + path.string() +
                     " to fsync it: " + std::strerror(errno));
  }
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    throw WriteError(named.string() + ": fsync of " + path.string() + " failed: " + std::strerror(err));
  }
  ::close(fd);
}

// Writes one file under `<path>.tmp` and, on commit(), moves it to `<path>` (see store.hpp). If commit()
// is not reached (an exception), the temporary file is removed and `<path>` is untouched.
class Writer {
 public:
  explicit Writer(fs::path path) : path_(std::move(path)), tmp_(path_.string() + ".tmp") {
    PlistHandle fcpl(check(H5Pcreate(H5P_FILE_CREATE), "file creation properties"));
    // Links and attributes of the root group stay in its object header (checksummed, and simpler to
    // read by hand) rather than moving to dense storage past HDF5's default of 8.
    check(H5Pset_link_phase_change(fcpl.get(), 64, 48), "file creation properties");
    check(H5Pset_attr_phase_change(fcpl.get(), 32, 24), "file creation properties");
    // No access/modification times in the object headers: the same state gives the same bytes
    // (a resumed run's snapshots compare equal to an uninterrupted run's with cmp).
    check(H5Pset_obj_track_times(fcpl.get(), false), "file creation properties");
    PlistHandle fapl(check(H5Pcreate(H5P_FILE_ACCESS), "file access properties"));
    // The 1.10 file format: superblock, object headers and chunk indexes all carry checksums.
    check(H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V110, H5F_LIBVER_LATEST), "file access properties");
    check(H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG), "file access properties");
    // No HDF5 file locks: a write goes to a private temporary name, the runner has its own lock file,
    // and flock fails on some cluster file systems.
    check(H5Pset_file_locking(fapl.get(), false, true), "file access properties");
    file_ = FileHandle(check(H5Fcreate(tmp_.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()),
                             "create the temporary file " + tmp_.string()));
    created_ = true;
    try {
      stage("create");
    } catch (...) {
      discard();
      throw;
    }
  }

  ~Writer() {
    if (!committed_) discard();
  }

  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  void string_attribute(const char* name, std::string_view value) { attribute_on(file_.get(), name, value); }

  template <class T>
  void number_attribute(const char* name, T value) {
    SpaceHandle space(check(H5Screate(H5S_SCALAR), std::string("attribute ") + name));
    AttrHandle attr(
        check(H5Acreate2(file_.get(), name, file_type(&value), space.get(), H5P_DEFAULT, H5P_DEFAULT),
              std::string("attribute ") + name));
    check(H5Awrite(attr.get(), mem_type(&value), &value), std::string("attribute ") + name);
    check(attr.close(), std::string("attribute ") + name);
  }

  /// A per-particle dataset of `rows` x `cols` values (cols 1: shape (rows); 2: shape (rows x 2)),
  /// chunked, with the Fletcher32 checksum, and optional string attributes.
  template <class T>
  void dataset(const std::string& name, const T* data, std::size_t rows, int cols,
               const std::vector<std::pair<const char*, std::string>>& attributes = {}) {
    const std::string what = "dataset " + name;
    const int rank = cols == 1 ? 1 : 2;
    const std::array<hsize_t, 2> dims = {rows, static_cast<hsize_t>(cols)};
    // An empty dataset cannot have a fixed size of 0 with a chunk of 1 row, so it is extendible.
    const std::array<hsize_t, 2> max_dims = {rows == 0 ? H5S_UNLIMITED : rows, static_cast<hsize_t>(cols)};
    const std::array<hsize_t, 2> chunk = {chunk_rows(rows), static_cast<hsize_t>(cols)};
    SpaceHandle space(check(H5Screate_simple(rank, dims.data(), max_dims.data()), what));
    PlistHandle dcpl(check(H5Pcreate(H5P_DATASET_CREATE), what));
    check(H5Pset_chunk(dcpl.get(), rank, chunk.data()), what);
    check(H5Pset_fletcher32(dcpl.get()), what);
    check(H5Pset_obj_track_times(dcpl.get(), false), what);
    DatasetHandle dset(check(H5Dcreate2(file_.get(), name.c_str(), file_type(data), space.get(), H5P_DEFAULT,
                                        dcpl.get(), H5P_DEFAULT),
                             what));
    if (rows > 0) check(H5Dwrite(dset.get(), mem_type(data), H5S_ALL, H5S_ALL, H5P_DEFAULT, data), what);
    for (const auto& [attr_name, value] : attributes) attribute_on(dset.get(), attr_name, value);
    check(dset.close(), what);
    stage("dataset:" + name);
  }

  /// Writes the completeness mark, closes, syncs and renames the file to its final name.
  void commit() {
    stage("complete");
    number_attribute("complete", std::uint8_t{1});
    check(H5Fflush(file_.get(), H5F_SCOPE_GLOBAL), "flush");
    check(file_.close(), "close");
    fsync_path(tmp_, false, path_);
    stage("closed");
    if (std::rename(tmp_.c_str(), path_.c_str()) != 0) {
      throw WriteError(path_.string() + ": cannot rename " + tmp_.string() +
                       " to it: " + std::strerror(errno));
    }
    committed_ = true;
    const fs::path dir = path_.parent_path().empty() ? fs::path(".") : path_.parent_path();
    fsync_path(dir, true, path_);
  }

 private:
  template <class Id>
  Id check(Id id, const std::string& what) {
    if (id < 0) throw WriteError(path_.string() + ": cannot write " + what + ": " + hdf5_error_text());
    return id;
  }

  void attribute_on(hid_t location, const char* name, std::string_view value) {
    const std::string what = std::string("attribute ") + name;
    TypeHandle type = string_type(value.size());
    check(type.get(), what);
    SpaceHandle space(check(H5Screate(H5S_SCALAR), what));
    AttrHandle attr(
        check(H5Acreate2(location, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), what));
    std::string buffer(value);
    buffer.resize(std::max<std::size_t>(value.size(), 1), '\0');
    check(H5Awrite(attr.get(), type.get(), buffer.data()), what);
    check(attr.close(), what);
  }

  // Closes and deletes the temporary file of a write that did not finish.
  void discard() {
    file_.reset();
    if (created_) {
      std::error_code ec;
      fs::remove(tmp_, ec);
    }
  }

  fs::path path_;
  fs::path tmp_;
  FileHandle file_;
  bool created_ = false;
  bool committed_ = false;
};

void write_header(Writer& w, std::string_view format, const std::string& case_hash, const State& state) {
  w.string_attribute("format", format);
  w.string_attribute("case_hash", case_hash);
  w.number_attribute("step", state.step);
  w.number_attribute("time", state.time);
  w.number_attribute("dt", state.dt);
  w.string_attribute("code_version", code_version());
}

const double* as_doubles(const std::vector<Vec2>& v) { return v.empty() ? nullptr : v.front().data(); }

/// The points of an (M x 2) dataset read flat, x and y of each in turn.
std::vector<Vec2> as_vec2(const std::vector<double>& flat) {
  std::vector<Vec2> out(flat.size() / 2);
  if (!out.empty()) std::memcpy(out.front().data(), flat.data(), flat.size() * sizeof(double));
  return out;
}

std::vector<std::uint8_t> interface_column(const ParticleSet& p) {
  std::vector<std::uint8_t> out(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) out[i] = p.is_interface(i) ? 1 : 0;
  return out;
}

void write_particles(Writer& w, const ParticleSet& p) {
  const std::size_t n = p.size();
  w.dataset("position", as_doubles(p.position), n, 2);
  w.dataset("velocity", as_doubles(p.velocity), n, 2);
  w.dataset("pressure", p.pressure.data(), n, 1);
  w.dataset("phase", p.phase.data(), n, 1);
  w.dataset("kind", reinterpret_cast<const std::uint8_t*>(p.kind.data()), n, 1, {{"codes", kind_codes}});
  const std::vector<std::uint8_t> interface = interface_column(p);
  w.dataset("interface", interface.data(), n, 1);
  w.dataset("id", p.id.data(), n, 1);
}

// Reads one file and turns every problem into DamagedFile, naming the file.
class Reader {
 public:
  Reader(fs::path path, std::string_view expected_format) : path_(std::move(path)) {
    std::error_code ec;
    if (!fs::exists(path_, ec)) damaged("no such file");
    if (!fs::is_regular_file(path_, ec)) damaged("not a regular file");
    check_signature();
    PlistHandle fapl(H5Pcreate(H5P_FILE_ACCESS));
    if (fapl.get() >= 0) {
      H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG);
      H5Pset_file_locking(fapl.get(), false, true);  // see Writer
    }
    file_ = FileHandle(H5Fopen(path_.c_str(), H5F_ACC_RDONLY, fapl.get() >= 0 ? fapl.get() : H5P_DEFAULT));
    if (file_.get() < 0) {
      const std::string text = hdf5_error_text();
      if (text.find("truncated") != std::string::npos) damaged("truncated file (" + text + ")");
      damaged("cannot open as HDF5 (" + text + ")");
    }
    if (!has_attribute("format")) damaged("no root attribute `format`: not an mlpgr file");
    header_.format = string_attribute("format");
    if (header_.format != expected_format) {
      damaged("format is \"" + header_.format + "\", expected \"" + std::string(expected_format) + "\"");
    }
    if (!has_attribute("complete")) {
      damaged("no completeness mark (root attribute `complete`): the file was not finished by its writer");
    }
    const std::int64_t complete = integer_attribute("complete");
    if (complete != 1)
      damaged("completeness mark `complete` is " + std::to_string(complete) + ", expected 1");
    header_.case_hash = string_attribute("case_hash");
    header_.step = integer_attribute("step");
    header_.time = double_attribute("time");
    header_.dt = double_attribute("dt");
    header_.code_version = string_attribute("code_version");
  }

  [[noreturn]] void damaged(const std::string& what) const {
    throw DamagedFile(path_.string() + ": " + what);
  }
  [[noreturn]] void hdf5_damaged(const std::string& what) const {
    damaged(what + " (" + hdf5_error_text() + ")");
  }

  [[nodiscard]] const Header& header() const { return header_; }

  bool has_attribute(const char* name) const {
    const htri_t exists = H5Aexists(file_.get(), name);
    if (exists < 0) hdf5_damaged("cannot read the root group");
    return exists > 0;
  }

  std::string string_attribute(const char* name) const {
    AttrHandle attr = open_attribute(name);
    TypeHandle type(H5Aget_type(attr.get()));
    if (type.get() < 0) hdf5_damaged(std::string("cannot read root attribute `") + name + "`");
    if (H5Tget_class(type.get()) != H5T_STRING)
      damaged(std::string("root attribute `") + name + "` is not a string");
    const htri_t variable = H5Tis_variable_str(type.get());
    if (variable < 0) hdf5_damaged(std::string("cannot read root attribute `") + name + "`");
    if (variable > 0) {  // as written by h5py when someone edits a file by hand
      TypeHandle mem(H5Tcopy(H5T_C_S1));
      H5Tset_size(mem.get(), H5T_VARIABLE);
      char* text = nullptr;
      if (H5Aread(attr.get(), mem.get(), &text) < 0) {
        hdf5_damaged(std::string("cannot read root attribute `") + name + "`");
      }
      std::string out = text != nullptr ? text : "";
      H5free_memory(text);
      return out;
    }
    const std::size_t size = H5Tget_size(type.get());
    if (size == 0) hdf5_damaged(std::string("cannot read root attribute `") + name + "`");
    std::string out(size, '\0');
    if (H5Aread(attr.get(), type.get(), out.data()) < 0) {
      hdf5_damaged(std::string("cannot read root attribute `") + name + "`");
    }
    out.resize(std::min(out.find('\0'), out.size()));
    return out;
  }

  std::int64_t integer_attribute(const char* name) const {
    AttrHandle attr = open_attribute(name);
    TypeHandle type(H5Aget_type(attr.get()));
    if (type.get() < 0 || H5Tget_class(type.get()) != H5T_INTEGER) {
      damaged(std::string("root attribute `") + name + "` is not an integer");
    }
    std::int64_t value = 0;
    if (H5Aread(attr.get(), H5T_NATIVE_INT64, &value) < 0) {
      hdf5_damaged(std::string("cannot read root attribute `") + name + "`");
    }
    return value;
  }

  double double_attribute(const char* name) const {
    AttrHandle attr = open_attribute(name);
    TypeHandle type(H5Aget_type(attr.get()));
    if (type.get() < 0 || H5Tequal(type.get(), H5T_IEEE_F64LE) <= 0) {
      damaged(std::string("root attribute `") + name + "` is not an IEEE F64LE double");
    }
    double value = 0.0;
    if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0) {
      hdf5_damaged(std::string("cannot read root attribute `") + name + "`");
    }
    return value;
  }

  bool has_dataset(const std::string& name) const {
    const htri_t exists = H5Lexists(file_.get(), name.c_str(), H5P_DEFAULT);
    if (exists < 0) hdf5_damaged("cannot read the root group");
    return exists > 0;
  }

  /// Names of all links of the root group, in name order.
  std::vector<std::string> link_names() const {
    std::vector<std::string> names;
    auto add = [](hid_t, const char* name, const H5L_info_t*, void* data) -> herr_t {
      static_cast<std::vector<std::string>*>(data)->emplace_back(name);
      return 0;
    };
    hsize_t index = 0;
    if (H5Literate(file_.get(), H5_INDEX_NAME, H5_ITER_INC, &index, add, &names) < 0) {
      hdf5_damaged("cannot list the root group");
    }
    return names;
  }

  /// The row count of every per-particle dataset: that of `position`.
  void set_rows(std::size_t rows) { rows_ = rows; }
  [[nodiscard]] std::size_t rows() const { return rows_; }

  /// Shape of dataset `name`: (rows, components), components 1 for a 1-D dataset. Checks that the
  /// dataset carries the Fletcher32 checksum and has the file type T is stored as.
  template <class T>
  std::pair<std::size_t, int> shape(const DatasetHandle& dset, const std::string& name) const {
    PlistHandle dcpl(H5Dget_create_plist(dset.get()));
    if (dcpl.get() < 0) hdf5_damaged("cannot read dataset `" + name + "`");
    const int filters = H5Pget_nfilters(dcpl.get());
    bool fletcher = false;
    for (int i = 0; i < filters; ++i) {
      unsigned flags = 0;
      std::size_t n_values = 0;
      const H5Z_filter_t id = H5Pget_filter2(dcpl.get(), static_cast<unsigned>(i), &flags, &n_values, nullptr,
                                             0, nullptr, nullptr);
      if (id == H5Z_FILTER_FLETCHER32) fletcher = true;
    }
    if (!fletcher) damaged("dataset `" + name + "` has no Fletcher32 checksum: not written by mlpgr_store");
    TypeHandle type(H5Dget_type(dset.get()));
    if (type.get() < 0 || H5Tequal(type.get(), file_type(static_cast<const T*>(nullptr))) <= 0) {
      damaged("dataset `" + name + "` does not have the type " +
              file_type_name(static_cast<const T*>(nullptr)));
    }
    SpaceHandle space(H5Dget_space(dset.get()));
    const int rank = space.get() < 0 ? -1 : H5Sget_simple_extent_ndims(space.get());
    std::array<hsize_t, 2> dims = {0, 0};
    if (rank == 1 || rank == 2) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
    if (rank == 1) return {static_cast<std::size_t>(dims[0]), 1};
    if (rank == 2 && dims[1] == 2) return {static_cast<std::size_t>(dims[0]), 2};
    damaged("dataset `" + name + "` is neither (N) nor (N x 2)");
  }

  DatasetHandle open_dataset(const std::string& name) const {
    if (!has_dataset(name)) damaged("missing dataset `" + name + "`");
    DatasetHandle dset(H5Dopen2(file_.get(), name.c_str(), H5P_DEFAULT));
    if (dset.get() < 0) hdf5_damaged("cannot open dataset `" + name + "`");
    return dset;
  }

  /// Reads the whole dataset into `out` (rows * components values).
  template <class T>
  void read_into(const DatasetHandle& dset, const std::string& name, T* out, std::size_t rows) const {
    if (rows == 0) return;
    if (H5Dread(dset.get(), mem_type(out), H5S_ALL, H5S_ALL, H5P_DEFAULT, out) < 0) {
      const std::string text = hdf5_error_text();
      if (text.find("Fletcher32") != std::string::npos || text.find("checksum") != std::string::npos) {
        damaged("checksum failure in dataset `" + name + "`: its data are corrupted (" + text + ")");
      }
      damaged("cannot read dataset `" + name + "` (" + text + ")");
    }
  }

  /// Reads per-particle dataset `name` of `components` columns and checks its size against rows().
  template <class T>
  std::vector<T> read(const std::string& name, int components) const {
    const DatasetHandle dset = open_dataset(name);
    const auto [rows, cols] = shape<T>(dset, name);
    if (cols != components) {
      damaged("dataset `" + name + "` has shape " + shape_text(rows, cols) + ", expected " +
              shape_text(rows_, components));
    }
    if (rows != rows_) {
      damaged("inconsistent sizes: dataset `" + name + "` has " + std::to_string(rows) +
              " rows, `position` has " + std::to_string(rows_));
    }
    std::vector<T> out(rows * static_cast<std::size_t>(cols));
    read_into(dset, name, out.data(), rows);
    return out;
  }

  /// Reads a dataset of any length (not per particle) with `components` columns (1: 1-D).
  template <class T>
  std::vector<T> read_any(const std::string& name, int components = 1) const {
    const DatasetHandle dset = open_dataset(name);
    const auto [rows, cols] = shape<T>(dset, name);
    if (cols != components) {
      damaged("dataset `" + name + "` has shape " + shape_text(rows, cols) + ", expected " +
              (components == 1 ? std::string("(M)") : "(M x " + std::to_string(components) + ")"));
    }
    std::vector<T> out(rows * static_cast<std::size_t>(cols));
    read_into(dset, name, out.data(), rows);
    return out;
  }
  std::vector<Vec2> read_vec2(const std::string& name) const { return as_vec2(read<double>(name, 2)); }

  /// `position` first: its row count is the particle count N every other dataset must have.
  std::vector<Vec2> read_position() {
    const DatasetHandle dset = open_dataset("position");
    const auto [rows, cols] = shape<double>(dset, "position");
    if (cols != 2) damaged("dataset `position` has shape " + shape_text(rows, cols) + ", expected (N x 2)");
    rows_ = rows;
    return read_vec2("position");
  }

  std::vector<Kind> read_kind() const {
    const std::vector<std::uint8_t> raw = read<std::uint8_t>("kind", 1);
    std::vector<Kind> out(raw.size());
    for (std::size_t i = 0; i < raw.size(); ++i) {
      if (raw[i] > static_cast<std::uint8_t>(Kind::dummy)) {
        damaged("dataset `kind` has the unknown code " + std::to_string(raw[i]) + " at row " +
                std::to_string(i) + " (" + kind_codes + ")");
      }
      out[i] = static_cast<Kind>(raw[i]);
    }
    return out;
  }

  std::vector<std::uint8_t> read_interface() const {
    std::vector<std::uint8_t> out = read<std::uint8_t>("interface", 1);
    for (std::size_t i = 0; i < out.size(); ++i) {
      if (out[i] > 1) {
        damaged("dataset `interface` has the value " + std::to_string(out[i]) + " at row " +
                std::to_string(i) + ", expected 0 or 1");
      }
    }
    return out;
  }

  static std::string shape_text(std::size_t rows, int cols) {
    std::string text = "(";
    text += std::to_string(rows);
    text += cols == 1 ? ")" : " x 2)";
    return text;
  }

 private:
  void check_signature() const {
    static constexpr std::array<char, 8> signature = {'\x89', 'H', 'D', 'F', '\r', '\n', '\x1a', '\n'};
    std::array<char, 8> head{};
    std::ifstream in(path_, std::ios::binary);
    if (!in) damaged(std::string("cannot open: ") + std::strerror(errno));
    in.read(head.data(), static_cast<std::streamsize>(head.size()));
    if (in.gcount() != static_cast<std::streamsize>(head.size()) || head != signature) {
      damaged("not an HDF5 file (no HDF5 signature at its start: empty, truncated or overwritten)");
    }
  }

  AttrHandle open_attribute(const char* name) const {
    if (!has_attribute(name)) damaged(std::string("missing root attribute `") + name + "`");
    AttrHandle attr(H5Aopen(file_.get(), name, H5P_DEFAULT));
    if (attr.get() < 0) hdf5_damaged(std::string("cannot open root attribute `") + name + "`");
    return attr;
  }

  fs::path path_;
  FileHandle file_;
  Header header_;
  std::size_t rows_ = 0;
};

void check_extra_fields(const fs::path& path, const std::vector<ExtraField>& extra, std::size_t n) {
  std::set<std::string, std::less<>> seen;
  for (const ExtraField& f : extra) {
    const std::string where = path.string() + ": extra field `" + f.name + "`";
    if (f.name.empty() || f.name.find('/') != std::string::npos || f.name == "." || f.name == "..") {
      throw InputError(where + ": not a valid dataset name");
    }
    if (snapshot_datasets.count(f.name) != 0) throw InputError(where + ": is a standard dataset name");
    if (!seen.insert(f.name).second) throw InputError(where + ": given twice");
    if (f.components != 1 && f.components != 2) throw InputError(where + ": components must be 1 or 2");
    if (f.values.size() != n * static_cast<std::size_t>(f.components)) {
      throw InputError(where + ": has " + std::to_string(f.values.size()) + " values, expected " +
                       std::to_string(n * static_cast<std::size_t>(f.components)));
    }
  }
}

template <class Check>
void check_state(const fs::path& path, Check&& check) {
  try {
    check();
  } catch (const InputError& e) {
    throw InputError(path.string() + ": " + e.what());
  }
}

}  // namespace

std::string code_version() {
  return std::string("mlpgr ") + mlpgr::version + " (git " + mlpgr::git_commit + ")";
}

ExtraField ExtraField::scalar(std::string name, std::span<const double> values) {
  return ExtraField{std::move(name), 1, values};
}

ExtraField ExtraField::vector(std::string name, std::span<const Vec2> values) {
  const double* data = values.empty() ? nullptr : values.front().data();
  return ExtraField{std::move(name), 2, std::span<const double>(data, 2 * values.size())};
}

const ExtraData* Snapshot::find_extra(std::string_view name) const {
  for (const ExtraData& e : extra) {
    if (e.name == name) return &e;
  }
  return nullptr;
}

void write_snapshot(const fs::path& path, const State& state, const SnapshotInfo& info) {
  const ParticleSet& p = state.particles;
  check_state(path, [&] { p.check_consistent(); });
  check_extra_fields(path, info.extra, p.size());
  silence_hdf5();
  Writer w(path);
  write_header(w, snapshot_format, info.case_hash, state);
  write_particles(w, p);
  for (const ExtraField& f : info.extra) w.dataset(f.name, f.values.data(), p.size(), f.components);
  w.commit();
}

void write_checkpoint(const fs::path& path, const State& state, const CheckpointInfo& info) {
  check_state(path, [&] { state.check_consistent(); });
  const ParticleSet& p = state.particles;
  const std::size_t n = p.size();
  silence_hdf5();
  Writer w(path);
  write_header(w, checkpoint_format, info.case_hash, state);
  w.string_attribute("runner_state", info.runner_state);
  w.number_attribute("remesh_travel", state.remesh_travel);
  write_particles(w, p);
  w.dataset("pressure_other", p.pressure_other.data(), n, 1);
  w.dataset("flags", p.flags.data(), n, 1, {{"bits", flag_bits}});
  w.dataset("acceleration", as_doubles(state.acceleration), n, 2);
  w.dataset("nodal_pressure", state.nodal_pressure.data(), n, 1);
  w.dataset("nodal_pressure_other", state.nodal_pressure_other.data(), n, 1);
  if (!state.nodal_pressure_previous.empty()) {
    w.dataset("nodal_pressure_previous", state.nodal_pressure_previous.data(), n, 1);
  }
  if (state.pressure_interpolated) w.number_attribute("pressure_interpolated", std::int64_t{1});
  if (!state.pressure_acceleration.empty()) {
    w.dataset("pressure_acceleration", as_doubles(state.pressure_acceleration), n, 2);
  }
  const PreconditionerSource& pc = state.preconditioner;
  if (!pc.empty()) {
    // What the solve's multigrid hierarchy was built from (State::preconditioner), in compressed
    // rows, and what it was remapped onto: a resumed run builds (and remaps) the same hierarchy.
    const auto write_matrix = [&w](const std::string& prefix, const SparseMatrix& m) {
      const std::vector<std::int64_t> start(m.outerIndexPtr(), m.outerIndexPtr() + m.rows() + 1);
      const std::vector<std::int64_t> column(m.innerIndexPtr(), m.innerIndexPtr() + m.nonZeros());
      w.dataset(prefix + "row_start", start.data(), start.size(), 1);
      w.dataset(prefix + "column", column.data(), column.size(), 1);
      w.dataset(prefix + "value", m.valuePtr(), static_cast<std::size_t>(m.nonZeros()), 1);
    };
    w.number_attribute("preconditioner_step", pc.step);
    w.number_attribute("preconditioner_iterations", static_cast<std::int64_t>(pc.iterations));
    w.number_attribute("preconditioner_uses", static_cast<std::int64_t>(pc.uses));
    w.number_attribute("preconditioner_extra", static_cast<std::int64_t>(pc.extra));
    write_matrix("preconditioner_", pc.matrix);
    w.dataset("preconditioner_layout", pc.layout.data(), pc.layout.size(), 1);
    if (pc.can_remap()) {
      w.dataset("preconditioner_build_phase", pc.build_phase.data(), pc.build_phase.size(), 1);
      w.dataset("preconditioner_build_position", as_doubles(pc.build_position), pc.build_position.size(), 2);
    }
    if (pc.remap_step >= 0) {
      w.number_attribute("preconditioner_remap_step", pc.remap_step);
      write_matrix("preconditioner_remap_", pc.remap_matrix);
      w.dataset("preconditioner_remap_origin", pc.remap_origin.data(), pc.remap_origin.size(), 1);
    }
  }
  w.commit();
}

Snapshot read_snapshot(const fs::path& path) {
  silence_hdf5();
  Reader r(path, snapshot_format);
  Snapshot s;
  s.header = r.header();
  s.position = r.read_position();
  s.velocity = r.read_vec2("velocity");
  s.pressure = r.read<double>("pressure", 1);
  s.phase = r.read<std::uint8_t>("phase", 1);
  s.kind = r.read_kind();
  s.interface = r.read_interface();
  s.id = r.read<std::int64_t>("id", 1);
  for (const std::string& name : r.link_names()) {
    if (snapshot_datasets.count(name) != 0) continue;
    const DatasetHandle dset = r.open_dataset(name);
    const auto [rows, cols] = r.shape<double>(dset, name);
    if (rows != r.rows()) {
      r.damaged("inconsistent sizes: dataset `" + name + "` has " + std::to_string(rows) +
                " rows, `position` has " + std::to_string(r.rows()));
    }
    ExtraData e{name, cols, std::vector<double>(rows * static_cast<std::size_t>(cols))};
    r.read_into(dset, name, e.values.data(), rows);
    s.extra.push_back(std::move(e));
  }
  return s;
}

namespace {
/// State::preconditioner from its datasets and root attributes (the build's phases and positions
/// and the remap optional: checkpoints of earlier versions have neither), checked for consistency.
void read_preconditioner(const Reader& r, State& st) {
  const auto bad = [&r](const std::string& what) {
    r.damaged("inconsistent preconditioner datasets: " + what);
  };
  // A square matrix in compressed rows from <prefix>row_start, column and value.
  const auto read_matrix = [&](const std::string& prefix, const std::string& label) {
    const std::vector<std::int64_t> start = r.read_any<std::int64_t>(prefix + "row_start");
    const std::vector<std::int64_t> column = r.read_any<std::int64_t>(prefix + "column");
    const std::vector<double> value = r.read_any<double>(prefix + "value");
    if (start.size() < 2 || start.front() != 0 || start.back() != static_cast<std::int64_t>(column.size()) ||
        column.size() != value.size()) {
      bad(label + "row starts, columns and values do not match");
    }
    const auto rows = static_cast<std::int64_t>(start.size() - 1);
    if (rows > std::numeric_limits<std::int32_t>::max() ||
        value.size() > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
      bad(label + "more rows or entries than 32-bit indices hold");
    }
    for (std::int64_t i = 0; i < rows; ++i) {
      if (start[i + 1] < start[i]) bad(label + "row starts decrease at row " + std::to_string(i));
    }
    for (const std::int64_t j : column) {
      if (j < 0 || j >= rows)
        bad(label + "column " + std::to_string(j) + " outside 0.." + std::to_string(rows - 1));
    }
    SparseMatrix m(rows, rows);
    m.resizeNonZeros(static_cast<Eigen::Index>(value.size()));
    for (std::int64_t i = 0; i <= rows; ++i)
      m.outerIndexPtr()[i] = static_cast<SparseMatrix::StorageIndex>(start[i]);
    for (std::size_t k = 0; k < column.size(); ++k) {
      m.innerIndexPtr()[k] = static_cast<SparseMatrix::StorageIndex>(column[k]);
      m.valuePtr()[k] = value[k];
    }
    return m;
  };
  PreconditionerSource& pc = st.preconditioner;
  pc.matrix = read_matrix("preconditioner_", "");
  pc.layout = r.read_any<std::int64_t>("preconditioner_layout");
  pc.step = r.integer_attribute("preconditioner_step");
  pc.iterations = static_cast<int>(r.integer_attribute("preconditioner_iterations"));
  pc.uses = static_cast<int>(r.integer_attribute("preconditioner_uses"));
  pc.extra = static_cast<int>(r.integer_attribute("preconditioner_extra"));
  const std::int64_t rows = pc.matrix.rows();
  if (pc.step < 0 || pc.step > st.step) bad("built at step " + std::to_string(pc.step));
  if (r.has_dataset("preconditioner_build_phase")) {
    pc.build_phase = r.read_any<std::uint8_t>("preconditioner_build_phase");
    pc.build_position = as_vec2(r.read_any<double>("preconditioner_build_position", 2));
    if (pc.build_phase.size() != pc.build_position.size() ||
        static_cast<std::int64_t>(pc.build_phase.size()) >= rows) {
      bad("the build's phases and positions do not match its matrix");
    }
    for (const std::uint8_t ph : pc.build_phase) {
      if (ph > 1) bad("build phase " + std::to_string(ph));
    }
  }
  std::int64_t serving = rows;  // the rows of the system it serves now
  if (r.has_attribute("preconditioner_remap_step")) {
    pc.remap_step = r.integer_attribute("preconditioner_remap_step");
    pc.remap_matrix = read_matrix("preconditioner_remap_", "remap matrix: ");
    pc.remap_origin = r.read_any<std::int64_t>("preconditioner_remap_origin");
    serving = pc.remap_matrix.rows();
    if (pc.remap_step < pc.step || pc.remap_step > st.step)
      bad("remapped at step " + std::to_string(pc.remap_step));
    if (static_cast<std::int64_t>(pc.remap_origin.size()) != serving) bad("one origin per remapped row");
    for (const std::int64_t o : pc.remap_origin) {
      if (o < -1 || o >= rows)
        bad("origin " + std::to_string(o) + " outside -1.." + std::to_string(rows - 1));
    }
  }
  if (static_cast<std::int64_t>(pc.layout.size()) >= serving) bad("the layout is longer than the matrix");
}
}  // namespace

Checkpoint read_checkpoint(const fs::path& path) {
  silence_hdf5();
  Reader r(path, checkpoint_format);
  Checkpoint c;
  c.header = r.header();
  c.runner_state = r.string_attribute("runner_state");
  State& st = c.state;
  st.step = c.header.step;
  st.time = c.header.time;
  st.dt = c.header.dt;
  // Absent in checkpoints of earlier versions, whose runs remesh by step count only.
  if (r.has_attribute("remesh_travel")) st.remesh_travel = r.double_attribute("remesh_travel");
  ParticleSet& p = st.particles;
  p.position = r.read_position();
  p.velocity = r.read_vec2("velocity");
  p.pressure = r.read<double>("pressure", 1);
  p.pressure_other = r.read<double>("pressure_other", 1);
  p.phase = r.read<std::uint8_t>("phase", 1);
  p.kind = r.read_kind();
  p.flags = r.read<std::uint8_t>("flags", 1);
  p.id = r.read<std::int64_t>("id", 1);
  const std::vector<std::uint8_t> interface = r.read_interface();
  for (std::size_t i = 0; i < interface.size(); ++i) {
    if (interface[i] != (p.is_interface(i) ? 1 : 0)) {
      r.damaged("inconsistent datasets: `interface` and `flags` disagree at row " + std::to_string(i));
    }
  }
  st.acceleration = r.read_vec2("acceleration");
  st.nodal_pressure = r.read<double>("nodal_pressure", 1);
  st.nodal_pressure_other = r.read<double>("nodal_pressure_other", 1);
  if (r.has_dataset("nodal_pressure_previous")) st.nodal_pressure_previous = r.read<double>("nodal_pressure_previous", 1);
  st.pressure_interpolated = r.has_attribute("pressure_interpolated") && r.integer_attribute("pressure_interpolated") != 0;
  if (r.has_dataset("pressure_acceleration")) st.pressure_acceleration = r.read_vec2("pressure_acceleration");
  if (r.has_dataset("preconditioner_row_start")) read_preconditioner(r, st);
  return c;
}

std::string step_file_name(std::int64_t step) {
  if (step < 0) throw InputError("step_file_name: negative step " + std::to_string(step));
  std::array<char, 32> buffer{};
  std::snprintf(buffer.data(), buffer.size(), "%09lld.h5", static_cast<long long>(step));
  return buffer.data();
}

std::vector<StepFile> list_step_files(const fs::path& dir) {
  std::vector<StepFile> out;
  std::error_code ec;
  fs::directory_iterator it(dir, ec);
  if (ec) {
    if (ec == std::errc::no_such_file_or_directory) return out;
    throw InputError(dir.string() + ": cannot list the directory: " + ec.message());
  }
  for (const fs::directory_entry& entry : it) {
    const std::string name = entry.path().filename().string();
    if (name.size() < 4 || name.size() > 18 + 3 || name.compare(name.size() - 3, 3, ".h5") != 0) continue;
    const std::string_view digits(name.data(), name.size() - 3);
    if (!std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; })) continue;
    std::int64_t step = 0;
    const auto [end, err] = std::from_chars(digits.data(), digits.data() + digits.size(), step);
    if (err != std::errc() || end != digits.data() + digits.size()) continue;
    std::error_code type_ec;
    if (!entry.is_regular_file(type_ec)) continue;
    out.push_back({step, entry.path()});
  }
  std::sort(out.begin(), out.end(), [](const StepFile& a, const StepFile& b) {
    return a.step != b.step ? a.step < b.step : a.path.filename() < b.path.filename();
  });
  return out;
}

std::optional<FoundCheckpoint> latest_valid_checkpoint(const fs::path& dir, const SkipCallback& on_skip) {
  const std::vector<StepFile> files = list_checkpoints(dir);
  for (auto it = files.rbegin(); it != files.rend(); ++it) {
    try {
      return FoundCheckpoint{it->path, read_checkpoint(it->path)};
    } catch (const DamagedFile& e) {
      if (on_skip) on_skip(it->path, e.what());
    }
  }
  return std::nullopt;
}

std::vector<fs::path> rotate_checkpoints(const fs::path& dir, int keep) {
  if (keep < 1) throw InputError("rotate_checkpoints: keep must be >= 1, got " + std::to_string(keep));
  const std::vector<StepFile> files = list_checkpoints(dir);
  std::vector<fs::path> deleted;
  const std::size_t kept = static_cast<std::size_t>(keep);
  for (std::size_t i = 0; i + kept < files.size(); ++i) {
    std::error_code ec;
    fs::remove(files[i].path, ec);
    if (ec) throw WriteError(files[i].path.string() + ": cannot delete an old checkpoint: " + ec.message());
    deleted.push_back(files[i].path);
  }
  return deleted;
}

namespace testing {
void set_write_hook(std::function<void(std::string_view stage)> hook) { write_hook() = std::move(hook); }
}  // namespace testing

}  // namespace mlpgr::store
