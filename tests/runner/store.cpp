// mlpgr_store (runner/store): snapshots and checkpoints in HDF5, interfaces.md §4 and docs/formats.md.
// The truths checked are the contract of store.hpp:
//  - a round trip gives back the very bytes that were written (compared with memcmp, on random data
//    including denormals, -0.0, +-1e308, the largest double and infinities), for N = 0, 1, and sizes
//    that span more than one chunk;
//  - a damaged file (not HDF5, truncated, a flipped byte, no completeness mark, wrong format, a missing
//    dataset, inconsistent sizes) is rejected with DamagedFile naming the file and what is wrong; a
//    sweep that flips every byte of a small checkpoint in turn shows that no flip gives silently wrong
//    data, and that every flip inside a data chunk is caught;
//  - writes are atomic: a write that fails or crashes midway never leaves a file under the final name;
//  - the run-directory helpers sort by step, ignore leftovers, fall back past damaged checkpoints
//    reporting each, and rotate keeping the newest.
#include "store.hpp"

#include <fcntl.h>
#include <hdf5.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace mlpgr::store {
namespace {

namespace fs = std::filesystem;

// A fresh directory per test, removed afterwards.
class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string pattern = (fs::temp_directory_path() / "mlpgr_store_XXXXXX").string();
    ASSERT_NE(::mkdtemp(pattern.data()), nullptr);
    dir_ = pattern;
  }
  void TearDown() override {
    testing::set_write_hook({});
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

// Finite and infinite doubles that stress a bit-exact store: signed zeros, denormals, the extremes of
// the range, plus random bit patterns (NaNs excluded, so that == comparisons stay meaningful too).
double random_double(std::mt19937_64& rng) {
  static const std::array<double, 14> extremes = {0.0,
                                                  -0.0,
                                                  std::numeric_limits<double>::denorm_min(),
                                                  -std::numeric_limits<double>::denorm_min(),
                                                  2.2250738585072009e-308,  // largest denormal
                                                  std::numeric_limits<double>::min(),
                                                  1e308,
                                                  -1e308,
                                                  std::numeric_limits<double>::max(),
                                                  std::numeric_limits<double>::lowest(),
                                                  std::numeric_limits<double>::infinity(),
                                                  -std::numeric_limits<double>::infinity(),
                                                  std::numeric_limits<double>::epsilon(),
                                                  1.0 / 3.0};
  const std::uint64_t r = rng();
  if (r % 4 == 0) return extremes[(r >> 8) % extremes.size()];
  std::uint64_t bits = rng();
  double x = std::bit_cast<double>(bits);
  if (std::isnan(x))
    x = std::bit_cast<double>(bits & ~(std::uint64_t{1} << 62));  // exponent no longer all 1s
  return x;
}

Vec2 random_vec2(std::mt19937_64& rng) {
  const double x = random_double(rng);
  return Vec2(x, random_double(rng));
}

State random_state(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  State s;
  ParticleSet& p = s.particles;
  p.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    p.id[i] = static_cast<std::int64_t>(rng());
    p.position[i] = random_vec2(rng);
    p.velocity[i] = random_vec2(rng);
    p.pressure[i] = random_double(rng);
    p.pressure_other[i] = random_double(rng);
    p.phase[i] = static_cast<std::uint8_t>(rng());
    p.kind[i] = static_cast<Kind>(rng() % 3);
    p.flags[i] = static_cast<std::uint8_t>(rng());
  }
  if (n > 0) {
    p.id[0] = std::numeric_limits<std::int64_t>::min();
    p.id[n - 1] = std::numeric_limits<std::int64_t>::max();
  }
  s.time = random_double(rng);
  s.step = static_cast<std::int64_t>(rng() >> 1);
  s.dt = std::numeric_limits<double>::denorm_min();
  s.remesh_travel = random_double(rng);
  s.acceleration.resize(n);
  s.nodal_pressure.resize(n);
  s.nodal_pressure_other.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    s.acceleration[i] = random_vec2(rng);
    s.nodal_pressure[i] = random_double(rng);
    s.nodal_pressure_other[i] = random_double(rng);
  }
  // The optional previous pressures (the extrapolated warm start) and the implicit viscous term's
  // q: present at even sizes, absent at odd.
  if (n % 2 == 0) {
    s.nodal_pressure_previous.resize(n);
    s.pressure_acceleration.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      s.nodal_pressure_previous[i] = random_double(rng);
      s.pressure_acceleration[i] = random_vec2(rng);
    }
    s.pressure_interpolated = (rng() & 1) != 0;
  }
  return s;
}

template <class T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

bool same_bytes(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

#define EXPECT_SAME_BYTES(a, b) EXPECT_TRUE(same_bytes(a, b)) << #a " differs from " #b

std::vector<std::uint8_t> interface_of(const ParticleSet& p) {
  std::vector<std::uint8_t> out(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) out[i] = p.flags[i] & flag::interface;
  return out;
}

bool same_checkpoint(const Checkpoint& a, const Checkpoint& b) {
  const ParticleSet& p = a.state.particles;
  const ParticleSet& q = b.state.particles;
  return a.header.format == b.header.format && a.header.case_hash == b.header.case_hash &&
         a.header.step == b.header.step && same_bytes(a.header.time, b.header.time) &&
         same_bytes(a.header.dt, b.header.dt) && a.header.code_version == b.header.code_version &&
         a.runner_state == b.runner_state && a.state.step == b.state.step &&
         same_bytes(a.state.time, b.state.time) && same_bytes(a.state.dt, b.state.dt) &&
         same_bytes(a.state.remesh_travel, b.state.remesh_travel) && same_bytes(p.id, q.id) &&
         same_bytes(p.position, q.position) && same_bytes(p.velocity, q.velocity) &&
         same_bytes(p.pressure, q.pressure) && same_bytes(p.pressure_other, q.pressure_other) &&
         same_bytes(p.phase, q.phase) && same_bytes(p.kind, q.kind) && same_bytes(p.flags, q.flags) &&
         same_bytes(a.state.acceleration, b.state.acceleration) &&
         same_bytes(a.state.nodal_pressure, b.state.nodal_pressure) &&
         same_bytes(a.state.nodal_pressure_other, b.state.nodal_pressure_other) &&
         same_bytes(a.state.nodal_pressure_previous, b.state.nodal_pressure_previous) &&
         a.state.pressure_interpolated == b.state.pressure_interpolated &&
         same_bytes(a.state.pressure_acceleration, b.state.pressure_acceleration);
}

std::vector<char> read_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_bytes(const fs::path& path, const std::vector<char>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

void flip_byte(const fs::path& path, std::uint64_t offset) {
  std::vector<char> bytes = read_bytes(path);
  ASSERT_LT(offset, bytes.size());
  bytes[offset] = static_cast<char>(bytes[offset] ^ 0xFF);
  write_bytes(path, bytes);
}

// Address and size in the file of chunk `index` of dataset `name` (HDF5 >= 1.10.5).
std::pair<std::uint64_t, std::uint64_t> chunk_location(const fs::path& path, const char* name,
                                                       hsize_t index) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t dset = H5Dopen2(file, name, H5P_DEFAULT);
  haddr_t address = HADDR_UNDEF;
  hsize_t size = 0;
  unsigned filter_mask = 0;
  std::array<hsize_t, 2> offset{};
  const hid_t space = H5Dget_space(dset);
  const herr_t status = H5Dget_chunk_info(dset, space, index, offset.data(), &filter_mask, &address, &size);
  H5Sclose(space);
  H5Dclose(dset);
  H5Fclose(file);
  EXPECT_GE(status, 0) << "chunk " << index << " of " << name;
  return {address, size};
}

// All chunk byte ranges of every dataset of the file.
std::vector<std::pair<std::uint64_t, std::uint64_t>> all_chunks(const fs::path& path) {
  std::vector<std::pair<std::uint64_t, std::uint64_t>> out;
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  std::vector<std::string> names;
  H5Literate(
      file, H5_INDEX_NAME, H5_ITER_INC, nullptr,
      [](hid_t, const char* name, const H5L_info_t*, void* data) -> herr_t {
        static_cast<std::vector<std::string>*>(data)->emplace_back(name);
        return 0;
      },
      &names);
  for (const std::string& name : names) {
    const hid_t dset = H5Dopen2(file, name.c_str(), H5P_DEFAULT);
    const hid_t space = H5Dget_space(dset);
    hsize_t count = 0;
    H5Dget_num_chunks(dset, space, &count);
    for (hsize_t k = 0; k < count; ++k) {
      haddr_t address = HADDR_UNDEF;
      hsize_t size = 0;
      unsigned mask = 0;
      std::array<hsize_t, 2> offset{};
      if (H5Dget_chunk_info(dset, space, k, offset.data(), &mask, &address, &size) >= 0) {
        out.emplace_back(address, size);
      }
    }
    H5Sclose(space);
    H5Dclose(dset);
  }
  H5Fclose(file);
  return out;
}

// Runs f on the file opened read-write with the HDF5 API (to damage it in a precise way).
template <class F>
void edit_file(const fs::path& path, F&& f) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  f(file);
  H5Fclose(file);
}

// The message of the DamagedFile that reading `path` throws ("" if it does not throw, which fails).
template <class Read>
std::string damage_message(const fs::path& path, Read&& read) {
  try {
    read(path);
  } catch (const DamagedFile& e) {
    const std::string message = e.what();
    EXPECT_EQ(message.rfind(path.string(), 0), 0u) << "the message must start with the file: " << message;
    return message;
  }
  ADD_FAILURE() << path << " was accepted";
  return "";
}

auto read_checkpoint_fn = [](const fs::path& p) { (void)read_checkpoint(p); };
auto read_snapshot_fn = [](const fs::path& p) { (void)read_snapshot(p); };

void write_good_checkpoint(const fs::path& path, std::size_t n, std::uint64_t seed) {
  write_checkpoint(path, random_state(n, seed), CheckpointInfo{"hash-" + std::to_string(seed), "{}"});
}

class RoundTrip : public StoreTest, public ::testing::WithParamInterface<std::size_t> {};

TEST_P(RoundTrip, SnapshotGivesBackTheSameBytes) {
  const std::size_t n = GetParam();
  const State s = random_state(n, 1000 + n);
  std::mt19937_64 rng(7);
  std::vector<double> curvature(n);
  std::vector<Vec2> normal(n);
  for (std::size_t i = 0; i < n; ++i) {
    curvature[i] = random_double(rng);
    normal[i] = random_vec2(rng);
  }
  SnapshotInfo info{"0123abcd",
                    {ExtraField::scalar("curvature", curvature), ExtraField::vector("normal", normal),
                     ExtraField::scalar("pressure_other", s.particles.pressure_other)}};
  const fs::path path = dir_ / step_file_name(s.step);
  write_snapshot(path, s, info);
  EXPECT_FALSE(fs::exists(path.string() + ".tmp"));

  const Snapshot r = read_snapshot(path);
  EXPECT_EQ(r.header.format, snapshot_format);
  EXPECT_EQ(r.header.case_hash, "0123abcd");
  EXPECT_EQ(r.header.step, s.step);
  EXPECT_SAME_BYTES(r.header.time, s.time);
  EXPECT_SAME_BYTES(r.header.dt, s.dt);
  EXPECT_EQ(r.header.code_version, code_version());
  ASSERT_EQ(r.size(), n);
  EXPECT_SAME_BYTES(r.id, s.particles.id);
  EXPECT_SAME_BYTES(r.position, s.particles.position);
  EXPECT_SAME_BYTES(r.velocity, s.particles.velocity);
  EXPECT_SAME_BYTES(r.pressure, s.particles.pressure);
  EXPECT_SAME_BYTES(r.phase, s.particles.phase);
  EXPECT_SAME_BYTES(r.kind, s.particles.kind);
  EXPECT_SAME_BYTES(r.interface, interface_of(s.particles));
  ASSERT_EQ(r.extra.size(), 3u);
  EXPECT_EQ(r.extra[0].name, "curvature");  // sorted by name
  EXPECT_EQ(r.extra[1].name, "normal");
  EXPECT_EQ(r.extra[2].name, "pressure_other");
  const ExtraData* c = r.find_extra("curvature");
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->components, 1);
  EXPECT_SAME_BYTES(c->values, curvature);
  const ExtraData* nm = r.find_extra("normal");
  ASSERT_NE(nm, nullptr);
  EXPECT_EQ(nm->components, 2);
  ASSERT_EQ(nm->values.size(), 2 * n);
  EXPECT_TRUE(n == 0 || std::memcmp(nm->values.data(), normal.data(), 2 * n * sizeof(double)) == 0);
  EXPECT_SAME_BYTES(r.find_extra("pressure_other")->values, s.particles.pressure_other);
  EXPECT_EQ(r.find_extra("missing"), nullptr);
}

TEST_P(RoundTrip, CheckpointGivesBackTheSameBytes) {
  const std::size_t n = GetParam();
  const State s = random_state(n, 2000 + n);
  const std::string runner_state =
      R"({"next_snapshot_time": 0.125, "snapshots": 12, "fluid": "eau liquide \u00e9"})";
  const fs::path path = dir_ / step_file_name(s.step);
  write_checkpoint(path, s, CheckpointInfo{"feedbeef", runner_state});

  const Checkpoint c = read_checkpoint(path);
  EXPECT_EQ(c.header.format, checkpoint_format);
  EXPECT_EQ(c.header.case_hash, "feedbeef");
  EXPECT_EQ(c.header.code_version, code_version());
  EXPECT_EQ(c.runner_state, runner_state);
  EXPECT_EQ(c.state.step, s.step);
  EXPECT_SAME_BYTES(c.state.time, s.time);
  EXPECT_SAME_BYTES(c.state.dt, s.dt);
  EXPECT_SAME_BYTES(c.state.remesh_travel, s.remesh_travel);
  const ParticleSet& p = s.particles;
  const ParticleSet& q = c.state.particles;
  EXPECT_SAME_BYTES(q.id, p.id);
  EXPECT_SAME_BYTES(q.position, p.position);
  EXPECT_SAME_BYTES(q.velocity, p.velocity);
  EXPECT_SAME_BYTES(q.pressure, p.pressure);
  EXPECT_SAME_BYTES(q.pressure_other, p.pressure_other);
  EXPECT_SAME_BYTES(q.phase, p.phase);
  EXPECT_SAME_BYTES(q.kind, p.kind);
  EXPECT_SAME_BYTES(q.flags, p.flags);
  EXPECT_SAME_BYTES(c.state.acceleration, s.acceleration);
  EXPECT_SAME_BYTES(c.state.nodal_pressure, s.nodal_pressure);
  EXPECT_SAME_BYTES(c.state.nodal_pressure_other, s.nodal_pressure_other);
  EXPECT_SAME_BYTES(c.state.nodal_pressure_previous, s.nodal_pressure_previous);
  EXPECT_EQ(c.state.pressure_interpolated, s.pressure_interpolated);
  EXPECT_SAME_BYTES(c.state.pressure_acceleration, s.pressure_acceleration);
  EXPECT_NO_THROW(c.state.check_consistent());
}

// 0 and 1 particles; 1000 (one chunk); 70000 (a full 65536-row chunk plus a partial edge chunk).
INSTANTIATE_TEST_SUITE_P(Sizes, RoundTrip, ::testing::Values(0, 1, 1000, 70000));

TEST_F(StoreTest, RunnerStateMayBeEmptyOrLarge) {
  const State s = random_state(3, 5);
  for (const std::string& text : {std::string(), std::string(200000, 'x')}) {
    const fs::path path = dir_ / "c.h5";
    write_checkpoint(path, s, CheckpointInfo{"", text});
    const Checkpoint c = read_checkpoint(path);
    EXPECT_EQ(c.runner_state, text);
    EXPECT_EQ(c.header.case_hash, "");
  }
}

// The layout that h5py and h5dump users see (docs/formats.md): every dataset chunked with Fletcher32,
// the kind codes named, the root attributes typed as documented.
TEST_F(StoreTest, EveryDatasetIsChunkedWithFletcher32AndAttributesAreTyped) {
  const fs::path path = dir_ / "c.h5";
  write_good_checkpoint(path, 10, 3);
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  // 10 particles (even): random_state adds the optional nodal_pressure_previous and pressure_acceleration.
  const std::vector<std::string> expected = {"acceleration",
                                             "flags",
                                             "id",
                                             "interface",
                                             "kind",
                                             "nodal_pressure",
                                             "nodal_pressure_other",
                                             "nodal_pressure_previous",
                                             "phase",
                                             "position",
                                             "pressure",
                                             "pressure_acceleration",
                                             "pressure_other",
                                             "velocity"};
  for (const std::string& name : expected) {
    const hid_t dset = H5Dopen2(file, name.c_str(), H5P_DEFAULT);
    ASSERT_GE(dset, 0) << name;
    const hid_t dcpl = H5Dget_create_plist(dset);
    EXPECT_EQ(H5Pget_layout(dcpl), H5D_CHUNKED) << name;
    bool fletcher = false;
    for (int i = 0; i < H5Pget_nfilters(dcpl); ++i) {
      unsigned flags = 0;
      std::size_t nv = 0;
      if (H5Pget_filter2(dcpl, static_cast<unsigned>(i), &flags, &nv, nullptr, 0, nullptr, nullptr) ==
          H5Z_FILTER_FLETCHER32) {
        fletcher = true;
      }
    }
    EXPECT_TRUE(fletcher) << name;
    H5Pclose(dcpl);
    H5Dclose(dset);
  }
  EXPECT_GT(H5Aexists_by_name(file, "kind", "codes", H5P_DEFAULT), 0);
  auto attr_type_is = [file](const char* name, hid_t type) {
    const hid_t attr = H5Aopen(file, name, H5P_DEFAULT);
    const hid_t t = H5Aget_type(attr);
    const bool ok = H5Tequal(t, type) > 0;
    H5Tclose(t);
    H5Aclose(attr);
    return ok;
  };
  EXPECT_TRUE(attr_type_is("step", H5T_STD_I64LE));
  EXPECT_TRUE(attr_type_is("time", H5T_IEEE_F64LE));
  EXPECT_TRUE(attr_type_is("dt", H5T_IEEE_F64LE));
  EXPECT_TRUE(attr_type_is("remesh_travel", H5T_IEEE_F64LE));
  EXPECT_TRUE(attr_type_is("complete", H5T_STD_U8LE));
  H5Fclose(file);
}

TEST_F(StoreTest, TruncatedCheckpointIsRejectedAtEveryCut) {
  const fs::path good = dir_ / "good.h5";
  write_good_checkpoint(good, 1000, 11);
  const std::vector<char> bytes = read_bytes(good);
  const std::size_t size = bytes.size();
  ASSERT_GT(size, 40000u);  // 1000 particles of ~70 bytes each
  const fs::path cut = dir_ / "cut.h5";
  for (std::size_t keep : {std::size_t{0}, std::size_t{4}, std::size_t{100}, std::size_t{2048}, size / 4,
                           size / 2, size - 4096, size - 1}) {
    write_bytes(cut, std::vector<char>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(keep)));
    const std::string message = damage_message(cut, read_checkpoint_fn);
    if (keep < 8) {
      EXPECT_NE(message.find("not an HDF5 file"), std::string::npos) << keep << ": " << message;
    } else {
      EXPECT_NE(message.find("truncated"), std::string::npos) << keep << ": " << message;
    }
  }
}

// A flipped byte inside a dataset's raw data: the chunk is located with H5Dget_chunk_info so the flip
// lands in data, and the same read with HDF5's checksum verification disabled shows that the data really
// changed, i.e. that Fletcher32 is what catches it.
TEST_F(StoreTest, FlippedDataByteFailsTheFletcher32Checksum) {
  const fs::path path = dir_ / "c.h5";
  const State s = random_state(100000, 12);  // velocity: two chunks of 50000 rows
  write_checkpoint(path, s, CheckpointInfo{"h", "{}"});
  const auto [address, size] = chunk_location(path, "velocity", 1);
  ASSERT_NE(address, HADDR_UNDEF);
  EXPECT_EQ(size, 50000u * 16u + 4u);  // the rows' bytes plus the 4-byte Fletcher32 checksum
  flip_byte(path, address + size / 2);

  const std::string message = damage_message(path, read_checkpoint_fn);
  EXPECT_NE(message.find("checksum failure in dataset `velocity`"), std::string::npos) << message;

  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const hid_t dset = H5Dopen2(file, "velocity", H5P_DEFAULT);
  const hid_t dxpl = H5Pcreate(H5P_DATASET_XFER);
  H5Pset_edc_check(dxpl, H5Z_DISABLE_EDC);
  std::vector<Vec2> unchecked(s.particles.size());
  ASSERT_GE(H5Dread(dset, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, dxpl, unchecked.data()), 0);
  H5Pclose(dxpl);
  H5Dclose(dset);
  H5Fclose(file);
  EXPECT_FALSE(same_bytes(unchecked, s.particles.velocity)) << "the flip did not change the data";
}

TEST_F(StoreTest, FlippedDataByteInASnapshotIsReported) {
  const fs::path path = dir_ / "s.h5";
  const State s = random_state(2000, 13);
  const std::vector<double> curvature(2000, 1.5);
  write_snapshot(path, s, SnapshotInfo{"h", {ExtraField::scalar("curvature", curvature)}});
  const auto [address, size] = chunk_location(path, "curvature", 0);
  flip_byte(path, address + 100);
  const std::string message = damage_message(path, read_snapshot_fn);
  EXPECT_NE(message.find("checksum failure in dataset `curvature`"), std::string::npos) << message;
}

// Every single byte of a small checkpoint flipped in turn (XOR 0xFF): the reader must either reject the
// file or return exactly the original content (the byte was unused), and must reject every flip that
// lands inside a data chunk. HDF5 must not keep the damaged file open afterwards.
TEST_F(StoreTest, NoSingleByteFlipGivesSilentlyWrongData) {
  const fs::path good = dir_ / "good.h5";
  write_good_checkpoint(good, 6, 14);
  const Checkpoint original = read_checkpoint(good);
  const std::vector<char> bytes = read_bytes(good);
  const auto chunks = all_chunks(good);
  ASSERT_EQ(chunks.size(), 14u);  // one chunk per dataset (the two optional ones too: 6 particles, even)
  const fs::path damaged = dir_ / "damaged.h5";
  std::size_t rejected = 0;
  std::size_t harmless = 0;
  std::size_t chunk_bytes = 0;
  write_bytes(damaged, bytes);
  // One byte is changed in place and restored after each read (rewriting the whole file each time is
  // slow on ext4, which flushes a file truncated and rewritten).
  const int fd = ::open(damaged.c_str(), O_WRONLY);
  ASSERT_GE(fd, 0);
  auto put = [fd](std::size_t k, char value) {
    ASSERT_EQ(::pwrite(fd, &value, 1, static_cast<off_t>(k)), 1);
  };
  for (std::size_t k = 0; k < bytes.size(); ++k) {
    put(k, static_cast<char>(bytes[k] ^ 0xFF));
    bool in_chunk = false;
    for (const auto& [address, size] : chunks) in_chunk = in_chunk || (k >= address && k < address + size);
    chunk_bytes += in_chunk ? 1 : 0;
    try {
      const Checkpoint c = read_checkpoint(damaged);
      ++harmless;
      EXPECT_TRUE(same_checkpoint(c, original))
          << "byte " << k << " flipped gives different data, unreported";
      EXPECT_FALSE(in_chunk) << "byte " << k << " inside a data chunk went unnoticed";
    } catch (const DamagedFile&) {
      ++rejected;
    }
    put(k, bytes[k]);
    ASSERT_EQ(H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL), 0) << "HDF5 objects left open after byte " << k;
  }
  std::printf("[ flip sweep ] %zu bytes: %zu rejected, %zu harmless (unused bytes), %zu inside data chunks\n",
              bytes.size(), rejected, harmless, chunk_bytes);
  ::close(fd);
  EXPECT_GT(chunk_bytes, 0u);
}

TEST_F(StoreTest, MissingOrZeroCompletenessMarkIsRejected) {
  const fs::path path = dir_ / "c.h5";
  write_good_checkpoint(path, 10, 15);
  edit_file(path, [](hid_t file) { ASSERT_GE(H5Adelete(file, "complete"), 0); });
  std::string message = damage_message(path, read_checkpoint_fn);
  EXPECT_NE(message.find("no completeness mark"), std::string::npos) << message;

  write_good_checkpoint(path, 10, 15);
  edit_file(path, [](hid_t file) {
    const hid_t attr = H5Aopen(file, "complete", H5P_DEFAULT);
    const std::uint8_t zero = 0;
    H5Awrite(attr, H5T_NATIVE_UINT8, &zero);
    H5Aclose(attr);
  });
  message = damage_message(path, read_checkpoint_fn);
  EXPECT_NE(message.find("completeness mark `complete` is 0"), std::string::npos) << message;
}

TEST_F(StoreTest, WrongFormatIsRejected) {
  const fs::path snapshot = dir_ / "s.h5";
  write_snapshot(snapshot, random_state(4, 16), SnapshotInfo{"h", {}});
  std::string message = damage_message(snapshot, read_checkpoint_fn);
  EXPECT_NE(message.find(R"(format is "mlpgr-snapshot-1", expected "mlpgr-checkpoint-1")"), std::string::npos)
      << message;

  const fs::path checkpoint = dir_ / "c.h5";
  write_good_checkpoint(checkpoint, 4, 16);
  message = damage_message(checkpoint, read_snapshot_fn);
  EXPECT_NE(message.find(R"(expected "mlpgr-snapshot-1")"), std::string::npos) << message;

  const fs::path foreign = dir_ / "foreign.h5";  // an HDF5 file that is not ours
  const hid_t file = H5Fcreate(foreign.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  H5Fclose(file);
  message = damage_message(foreign, read_checkpoint_fn);
  EXPECT_NE(message.find("no root attribute `format`"), std::string::npos) << message;

  const fs::path text = dir_ / "text.h5";
  write_bytes(text, {'h', 'e', 'l', 'l', 'o', ' ', 'w', 'o', 'r', 'l', 'd', '\n'});
  message = damage_message(text, read_checkpoint_fn);
  EXPECT_NE(message.find("not an HDF5 file"), std::string::npos) << message;

  message = damage_message(dir_ / "absent.h5", read_checkpoint_fn);
  EXPECT_NE(message.find("no such file"), std::string::npos) << message;
}

TEST_F(StoreTest, MissingDatasetOrInconsistentSizesAreRejected) {
  const fs::path path = dir_ / "c.h5";
  write_good_checkpoint(path, 10, 17);
  edit_file(path, [](hid_t file) { H5Ldelete(file, "nodal_pressure", H5P_DEFAULT); });
  std::string message = damage_message(path, read_checkpoint_fn);
  EXPECT_NE(message.find("missing dataset `nodal_pressure`"), std::string::npos) << message;

  // `pressure` replaced by a well-formed dataset (chunked, Fletcher32) of 9 rows instead of 10.
  write_good_checkpoint(path, 10, 17);
  edit_file(path, [](hid_t file) {
    H5Ldelete(file, "pressure", H5P_DEFAULT);
    const hsize_t rows = 9;
    const hid_t space = H5Screate_simple(1, &rows, nullptr);
    const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_chunk(dcpl, 1, &rows);
    H5Pset_fletcher32(dcpl);
    const hid_t dset = H5Dcreate2(file, "pressure", H5T_IEEE_F64LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    const std::vector<double> values(9, 1.0);
    H5Dwrite(dset, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
    H5Dclose(dset);
    H5Pclose(dcpl);
    H5Sclose(space);
  });
  message = damage_message(path, read_checkpoint_fn);
  EXPECT_NE(message.find("inconsistent sizes: dataset `pressure` has 9 rows, `position` has 10"),
            std::string::npos)
      << message;
}

// State::preconditioner (the matrix a kept multigrid hierarchy was built from) goes into the
// checkpoint and comes back bit for bit; a state without one writes none of its datasets; and a
// matrix that is not one (a column outside it) is reported as damage, not accepted.
TEST_F(StoreTest, CheckpointKeepsThePreconditionerSourceBitForBit) {
  State s = random_state(100, 31);
  s.step = 40;
  const fs::path bare = dir_ / "bare.h5";
  write_checkpoint(bare, s, CheckpointInfo{"h", "{}"});
  EXPECT_TRUE(read_checkpoint(bare).state.preconditioner.empty());
  edit_file(bare, [](hid_t file) {
    for (const char* name : {"preconditioner_row_start", "preconditioner_column", "preconditioner_value",
                             "preconditioner_layout"}) {
      EXPECT_EQ(H5Lexists(file, name, H5P_DEFAULT), 0) << name;
    }
  });

  std::vector<Eigen::Triplet<double>> t;
  std::mt19937_64 rng(5);
  const int rows = 57;
  for (int r = 0; r < rows; ++r) {
    t.emplace_back(r, r, 1.0);
    t.emplace_back(r, (r * 7 + 3) % rows, random_double(rng));
    t.emplace_back(r, rows - 1, random_double(rng));
  }
  mlpgr::PreconditionerSource& pc = s.preconditioner;
  pc.matrix.resize(rows, rows);
  pc.matrix.setFromTriplets(t.begin(), t.end());
  for (int r = 0; r + 1 < rows; ++r) pc.layout.push_back(2 * r + (r % 3 == 0 ? 1 : 0));
  pc.step = 37;
  pc.iterations = 14;
  pc.uses = 2;
  pc.extra = 5;
  const fs::path path = dir_ / "c.h5";
  write_checkpoint(path, s, CheckpointInfo{"h", "{}"});
  const mlpgr::PreconditionerSource q = read_checkpoint(path).state.preconditioner;
  ASSERT_EQ(q.matrix.rows(), rows);
  ASSERT_EQ(q.matrix.nonZeros(), pc.matrix.nonZeros());
  EXPECT_EQ(std::memcmp(q.matrix.outerIndexPtr(), pc.matrix.outerIndexPtr(), (rows + 1) * sizeof(int)), 0);
  EXPECT_EQ(std::memcmp(q.matrix.innerIndexPtr(), pc.matrix.innerIndexPtr(), pc.matrix.nonZeros() * sizeof(int)), 0);
  EXPECT_EQ(std::memcmp(q.matrix.valuePtr(), pc.matrix.valuePtr(), pc.matrix.nonZeros() * sizeof(double)), 0);
  EXPECT_SAME_BYTES(q.layout, pc.layout);
  EXPECT_EQ(q.step, 37);
  EXPECT_EQ(q.iterations, 14);
  EXPECT_EQ(q.uses, 2);
  EXPECT_EQ(q.extra, 5);

  EXPECT_TRUE(q.build_phase.empty());
  EXPECT_EQ(q.remap_step, -1);

  // With the build's phases and positions and a remap (AmgHierarchy::remap) onto 60 unknowns: more
  // than the build had (Rayleigh-Taylor at 60 x 120 remaps 7441 onto 7449), so the layout is longer
  // than the build's matrix.
  for (int r = 0; r + 1 < rows; ++r) {
    pc.build_phase.push_back(static_cast<std::uint8_t>(r % 3 == 0 ? 1 : 0));
    pc.build_position.emplace_back(random_double(rng), random_double(rng));
  }
  const int remapped = 60;
  t.clear();
  for (int r = 0; r < remapped; ++r) {
    t.emplace_back(r, r, 1.0 + random_double(rng));
    t.emplace_back(r, (r * 5 + 1) % remapped, random_double(rng));
  }
  pc.remap_matrix.resize(remapped, remapped);
  pc.remap_matrix.setFromTriplets(t.begin(), t.end());
  for (int r = 0; r < remapped; ++r) pc.remap_origin.push_back(r % 11 == 0 ? -1 : (r * 3) % rows);
  pc.remap_step = 39;
  pc.layout.resize(remapped - 1);
  write_checkpoint(path, s, CheckpointInfo{"h", "{}"});
  const mlpgr::PreconditionerSource m = read_checkpoint(path).state.preconditioner;
  EXPECT_SAME_BYTES(m.build_phase, pc.build_phase);
  ASSERT_EQ(m.build_position.size(), pc.build_position.size());
  EXPECT_EQ(std::memcmp(m.build_position.data(), pc.build_position.data(),
                        pc.build_position.size() * sizeof(mlpgr::Vec2)),
            0);
  EXPECT_EQ(m.remap_step, 39);
  ASSERT_EQ(m.remap_matrix.rows(), remapped);
  ASSERT_EQ(m.remap_matrix.nonZeros(), pc.remap_matrix.nonZeros());
  EXPECT_EQ(std::memcmp(m.remap_matrix.valuePtr(), pc.remap_matrix.valuePtr(),
                        pc.remap_matrix.nonZeros() * sizeof(double)),
            0);
  EXPECT_SAME_BYTES(m.remap_origin, pc.remap_origin);
  EXPECT_SAME_BYTES(m.layout, pc.layout);

  pc.remap_origin[3] = rows;
  write_checkpoint(path, s, CheckpointInfo{"h", "{}"});
  std::string message = damage_message(path, read_checkpoint_fn);
  EXPECT_NE(message.find("inconsistent preconditioner datasets: origin 57 outside -1..56"), std::string::npos)
      << message;
  pc.remap_origin[3] = 0;

  pc.matrix.innerIndexPtr()[5] = rows + 2;
  write_checkpoint(path, s, CheckpointInfo{"h", "{}"});
  message = damage_message(path, read_checkpoint_fn);
  EXPECT_NE(message.find("inconsistent preconditioner datasets: column 59 outside 0..56"), std::string::npos)
      << message;
}

TEST_F(StoreTest, TruncatedSnapshotIsReported) {
  const fs::path path = dir_ / "s.h5";
  write_snapshot(path, random_state(500, 18), SnapshotInfo{"h", {}});
  std::vector<char> bytes = read_bytes(path);
  bytes.resize(bytes.size() / 2);
  write_bytes(path, bytes);
  const std::string message = damage_message(path, read_snapshot_fn);
  EXPECT_NE(message.find("truncated"), std::string::npos) << message;
}

TEST_F(StoreTest, InconsistentInputIsRefusedBeforeAnythingIsCreated) {
  const fs::path path = dir_ / "c.h5";
  State s = random_state(5, 19);
  s.acceleration.pop_back();
  EXPECT_THROW(write_checkpoint(path, s, CheckpointInfo{}), InputError);
  const State good = random_state(5, 19);
  const std::vector<double> short_field(4, 0.0);
  const std::vector<double> field(5, 0.0);
  EXPECT_THROW(write_snapshot(path, good, SnapshotInfo{"", {ExtraField::scalar("curvature", short_field)}}),
               InputError);
  EXPECT_THROW(write_snapshot(path, good, SnapshotInfo{"", {ExtraField::scalar("pressure", field)}}),
               InputError);
  EXPECT_THROW(write_snapshot(path, good, SnapshotInfo{"", {ExtraField::scalar("a/b", field)}}), InputError);
  EXPECT_THROW(
      write_snapshot(path, good,
                     SnapshotInfo{"", {ExtraField::scalar("c", field), ExtraField::scalar("c", field)}}),
      InputError);
  EXPECT_TRUE(fs::is_empty(dir_));
}

TEST_F(StoreTest, WriteIntoAMissingDirectoryNamesTheFile) {
  const fs::path path = dir_ / "no" / "such" / "dir" / "c.h5";
  try {
    write_good_checkpoint(path, 3, 20);
    ADD_FAILURE() << "no exception";
  } catch (const WriteError& e) {
    EXPECT_NE(std::string(e.what()).find(path.string()), std::string::npos) << e.what();
  }
}

// A writer that throws midway (here at each stage of the write in turn) leaves neither the final file
// nor its temporary, and an older file under the final name survives untouched.
TEST_F(StoreTest, FailedWriteLeavesNoFileAndKeepsThePreviousOne) {
  const fs::path path = dir_ / step_file_name(100);
  const State before = random_state(50, 21);
  write_checkpoint(path, before, CheckpointInfo{"old", "{}"});
  const Checkpoint old = read_checkpoint(path);
  const fs::path fresh = dir_ / step_file_name(200);
  for (const std::string stage : {"create", "dataset:position", "dataset:velocity", "dataset:flags",
                                  "dataset:nodal_pressure_other", "complete", "closed"}) {
    testing::set_write_hook([stage](std::string_view at) {
      if (at == stage) throw std::runtime_error("injected failure at " + stage);
    });
    EXPECT_THROW(write_checkpoint(path, random_state(50, 22), CheckpointInfo{"new", "{}"}),
                 std::runtime_error);
    EXPECT_THROW(write_checkpoint(fresh, random_state(50, 22), CheckpointInfo{"new", "{}"}),
                 std::runtime_error);
    testing::set_write_hook({});
    EXPECT_FALSE(fs::exists(fresh)) << stage;
    EXPECT_FALSE(fs::exists(fresh.string() + ".tmp")) << stage;
    EXPECT_FALSE(fs::exists(path.string() + ".tmp")) << stage;
    EXPECT_TRUE(same_checkpoint(read_checkpoint(path), old)) << stage;
  }
}

// A crash (the process dies with _exit) in the middle of a write, or after the temporary file is
// complete but before the rename: the final name never appears, the leftover .tmp is ignored by the
// directory helpers, and the next write of the same file succeeds.
TEST_F(StoreTest, CrashDuringWriteNeverLeavesAHalfWrittenFinalFile) {
  write_good_checkpoint(dir_ / step_file_name(10), 20, 23);
  for (const char* stage : {"dataset:pressure", "closed"}) {
    const fs::path path = dir_ / step_file_name(20);
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      testing::set_write_hook([stage](std::string_view at) {
        if (at == stage) ::_exit(0);
      });
      write_good_checkpoint(path, 20, 24);
      ::_exit(1);  // not reached if the hook fired
    }
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFEXITED(status));
    EXPECT_EQ(WEXITSTATUS(status), 0) << "the simulated crash did not happen at " << stage;
    EXPECT_FALSE(fs::exists(path)) << stage;
    EXPECT_TRUE(fs::exists(path.string() + ".tmp")) << stage;
    const auto files = list_checkpoints(dir_);
    ASSERT_EQ(files.size(), 1u);
    EXPECT_EQ(files[0].step, 10);
    const auto found = latest_valid_checkpoint(dir_);
    ASSERT_TRUE(found.has_value());
    EXPECT_EQ(found->path, dir_ / step_file_name(10));
  }
  write_good_checkpoint(dir_ / step_file_name(20), 20, 24);
  EXPECT_FALSE(fs::exists(dir_ / (step_file_name(20) + ".tmp")));
  EXPECT_EQ(latest_valid_checkpoint(dir_)->checkpoint.header.case_hash, "hash-24");
}

TEST(StepFileName, IsTheStepZeroPaddedToNineDigits) {
  EXPECT_EQ(step_file_name(0), "000000000.h5");
  EXPECT_EQ(step_file_name(1200), "000001200.h5");
  EXPECT_EQ(step_file_name(1234567890), "1234567890.h5");
  EXPECT_THROW((void)step_file_name(-1), InputError);
}

TEST_F(StoreTest, ListingSortsByStepAndIgnoresEverythingElse) {
  for (std::int64_t step : {30, 5, 1000000000, 999}) {
    std::ofstream(dir_ / step_file_name(step)) << "x";
  }
  for (const char* junk : {"000000060.h5.tmp", "notes.txt", "abc.h5", "12a.h5", ".h5", "000000007.H5"}) {
    std::ofstream(dir_ / junk) << "x";
  }
  fs::create_directory(dir_ / "000000070.h5");
  const auto files = list_snapshots(dir_);
  ASSERT_EQ(files.size(), 4u);
  EXPECT_EQ(files[0].step, 5);
  EXPECT_EQ(files[1].step, 30);
  EXPECT_EQ(files[2].step, 999);
  EXPECT_EQ(files[3].step, 1000000000);
  EXPECT_EQ(files[3].path, dir_ / "1000000000.h5");
  EXPECT_TRUE(list_checkpoints(dir_ / "absent").empty());
}

TEST_F(StoreTest, LatestValidCheckpointFallsBackAndReportsEachSkippedFile) {
  for (std::int64_t step : {10, 20, 30}) {
    State s = random_state(300, static_cast<std::uint64_t>(step));
    s.step = step;
    write_checkpoint(dir_ / step_file_name(step), s,
                     CheckpointInfo{"h", "{\"step\": " + std::to_string(step) + "}"});
  }
  std::ofstream(dir_ / (step_file_name(40) + ".tmp")) << "half-written";
  std::vector<std::pair<fs::path, std::string>> skipped;
  auto record = [&skipped](const fs::path& p, const std::string& why) { skipped.emplace_back(p, why); };

  auto found = latest_valid_checkpoint(dir_, record);
  ASSERT_TRUE(found.has_value());
  EXPECT_EQ(found->checkpoint.state.step, 30);
  EXPECT_TRUE(skipped.empty());

  // The newest truncated: step 20 is used, and step 30 is reported as truncated.
  const fs::path p30 = dir_ / step_file_name(30);
  std::vector<char> bytes = read_bytes(p30);
  bytes.resize(bytes.size() - 1000);
  write_bytes(p30, bytes);
  found = latest_valid_checkpoint(dir_, record);
  ASSERT_TRUE(found.has_value());
  EXPECT_EQ(found->path, dir_ / step_file_name(20));
  EXPECT_EQ(found->checkpoint.state.step, 20);
  EXPECT_EQ(found->checkpoint.runner_state, "{\"step\": 20}");
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_EQ(skipped[0].first, p30);
  EXPECT_NE(skipped[0].second.find(p30.string()), std::string::npos);
  EXPECT_NE(skipped[0].second.find("truncated"), std::string::npos) << skipped[0].second;

  // Step 20 with a flipped data byte as well: step 10, after reporting 30 then 20.
  skipped.clear();
  const fs::path p20 = dir_ / step_file_name(20);
  flip_byte(p20, chunk_location(p20, "position", 0).first + 7);
  found = latest_valid_checkpoint(dir_, record);
  ASSERT_TRUE(found.has_value());
  EXPECT_EQ(found->checkpoint.state.step, 10);
  ASSERT_EQ(skipped.size(), 2u);
  EXPECT_EQ(skipped[0].first, p30);
  EXPECT_EQ(skipped[1].first, p20);
  EXPECT_NE(skipped[1].second.find("checksum failure"), std::string::npos) << skipped[1].second;

  // Step 10 without its completeness mark: nothing valid is left.
  skipped.clear();
  edit_file(dir_ / step_file_name(10), [](hid_t file) { H5Adelete(file, "complete"); });
  EXPECT_FALSE(latest_valid_checkpoint(dir_, record).has_value());
  ASSERT_EQ(skipped.size(), 3u);
  EXPECT_NE(skipped[2].second.find("no completeness mark"), std::string::npos) << skipped[2].second;

  EXPECT_FALSE(latest_valid_checkpoint(dir_ / "absent").has_value());
}

TEST_F(StoreTest, RotationKeepsTheNewest) {
  for (std::int64_t step : {1, 2, 3, 4, 5}) write_good_checkpoint(dir_ / step_file_name(step), 2, 30);
  std::ofstream(dir_ / (step_file_name(0) + ".tmp")) << "leftover";
  const auto deleted = rotate_checkpoints(dir_, 2);
  ASSERT_EQ(deleted.size(), 3u);
  EXPECT_EQ(deleted[0], dir_ / step_file_name(1));
  EXPECT_EQ(deleted[2], dir_ / step_file_name(3));
  const auto left = list_checkpoints(dir_);
  ASSERT_EQ(left.size(), 2u);
  EXPECT_EQ(left[0].step, 4);
  EXPECT_EQ(left[1].step, 5);
  EXPECT_TRUE(fs::exists(dir_ / (step_file_name(0) + ".tmp")));  // not a checkpoint: left alone
  EXPECT_TRUE(rotate_checkpoints(dir_, 3).empty());
  EXPECT_THROW(rotate_checkpoints(dir_, 0), InputError);
}

}  // namespace
}  // namespace mlpgr::store
