// ParticleSet (engine/src/particles.cpp): the structure of arrays and its one reordering routine
// (style.md, convention 3: "one place that reorders them, all fields together"). The truth checked is
// the contract in particles.hpp: after reorder(order), field[i] == old field[order[i]] for every field,
// a particle keeps its id and all its data, and anything but a permutation is rejected with InputError.
#include "mlpgr/particles.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "mlpgr/errors.hpp"

namespace mlpgr {
namespace {

// Every field holds a value that is a distinct function of the particle, so a field permuted out of
// step with the others is caught.
ParticleSet make_set(std::size_t n) {
  ParticleSet s;
  for (std::size_t i = 0; i < n; ++i) {
    const auto k = static_cast<double>(i);
    s.add(Vec2(k, -k), Vec2(2 * k, 3 * k), static_cast<std::uint8_t>(i % 3), static_cast<Kind>(i % 3));
    s.pressure[i] = 10 * k + 0.5;
    s.pressure_other[i] = -7 * k;
    s.flags[i] = static_cast<std::uint8_t>(i % 2 == 0 ? flag::interface : 0);
  }
  return s;
}

void expect_particle_equal(const ParticleSet& a, std::size_t i, const ParticleSet& b, std::size_t j) {
  EXPECT_EQ(a.id[i], b.id[j]);
  EXPECT_EQ(a.position[i], b.position[j]);
  EXPECT_EQ(a.velocity[i], b.velocity[j]);
  EXPECT_EQ(a.pressure[i], b.pressure[j]);
  EXPECT_EQ(a.pressure_other[i], b.pressure_other[j]);
  EXPECT_EQ(a.phase[i], b.phase[j]);
  EXPECT_EQ(a.kind[i], b.kind[j]);
  EXPECT_EQ(a.flags[i], b.flags[j]);
}

TEST(ParticleSet, AddGivesConsecutiveIdsAndZeroPressures) {
  ParticleSet s;
  EXPECT_EQ(s.add(Vec2(1, 2), Vec2(3, 4), 1, Kind::wall), 0u);
  EXPECT_EQ(s.add(Vec2(5, 6), Vec2(7, 8), 0, Kind::fluid), 1u);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s.id, (std::vector<std::int64_t>{0, 1}));
  EXPECT_EQ(s.position[0], Vec2(1, 2));
  EXPECT_EQ(s.velocity[1], Vec2(7, 8));
  EXPECT_EQ(s.phase[0], 1);
  EXPECT_EQ(s.kind[0], Kind::wall);
  EXPECT_EQ(s.pressure[1], 0.0);
  EXPECT_EQ(s.pressure_other[1], 0.0);
  EXPECT_EQ(s.flags[0], 0);
  EXPECT_FALSE(s.is_interface(0));
  s.flags[0] |= flag::interface;
  EXPECT_TRUE(s.is_interface(0));
  EXPECT_NO_THROW(s.check_consistent());
}

TEST(ParticleSet, ResizeZeroesNewEntriesAndContinuesIds) {
  ParticleSet s = make_set(3);
  s.resize(5);
  s.check_consistent();
  EXPECT_EQ(s.id, (std::vector<std::int64_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(s.position[4], Vec2::Zero());
  EXPECT_EQ(s.velocity[3], Vec2::Zero());
  EXPECT_EQ(s.pressure[4], 0.0);
  EXPECT_EQ(s.kind[4], Kind::fluid);
  EXPECT_EQ(s.flags[3], 0);
  EXPECT_EQ(s.pressure[2], 20.5);  // old entries untouched
  s.resize(2);
  s.check_consistent();
  EXPECT_EQ(s.size(), 2u);
  EXPECT_EQ(s.id.back(), 1);
}

TEST(ParticleSet, ReorderPermutesEveryFieldTogether) {
  const ParticleSet before = make_set(257);
  std::vector<std::size_t> order(before.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::shuffle(order.begin(), order.end(), std::mt19937_64(42));

  ParticleSet s = before;
  s.reorder(order);
  s.check_consistent();
  ASSERT_EQ(s.size(), before.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    SCOPED_TRACE("slot " + std::to_string(i));
    expect_particle_equal(s, i, before, order[i]);  // field[i] == old field[order[i]], ids included
  }

  // The inverse permutation restores the original set exactly.
  std::vector<std::size_t> inverse(order.size());
  for (std::size_t i = 0; i < order.size(); ++i) inverse[order[i]] = i;
  s.reorder(inverse);
  for (std::size_t i = 0; i < s.size(); ++i) expect_particle_equal(s, i, before, i);
}

TEST(ParticleSet, IdsFollowTheirParticleThroughReorders) {
  ParticleSet s = make_set(50);
  std::mt19937_64 rng(1);
  for (int round = 0; round < 5; ++round) {
    std::vector<std::size_t> order(s.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::shuffle(order.begin(), order.end(), rng);
    s.reorder(order);
  }
  // make_set derived every field from the original index, which is the id.
  std::vector<std::int64_t> ids = s.id;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const auto k = static_cast<double>(s.id[i]);
    EXPECT_EQ(s.position[i], Vec2(k, -k));
    EXPECT_EQ(s.pressure[i], 10 * k + 0.5);
    EXPECT_EQ(s.phase[i], static_cast<std::uint8_t>(s.id[i] % 3));
  }
  std::sort(ids.begin(), ids.end());
  std::vector<std::int64_t> expected(50);
  std::iota(expected.begin(), expected.end(), std::int64_t{0});
  EXPECT_EQ(ids, expected);  // still each id exactly once
}

TEST(ParticleSet, ReorderRejectsAnythingButAPermutation) {
  const ParticleSet before = make_set(4);
  ParticleSet s = before;
  const std::vector<std::vector<std::size_t>> bad = {
      {0, 1, 2},        // too short
      {0, 1, 2, 3, 0},  // too long
      {0, 1, 1, 3},     // repeated index
      {0, 1, 2, 4},     // out of range
      {3, 2, 1, 99},    // out of range
  };
  for (const auto& order : bad) {
    EXPECT_THROW(s.reorder(order), InputError);
    // Rejected before anything moved.
    for (std::size_t i = 0; i < s.size(); ++i) expect_particle_equal(s, i, before, i);
  }
  ParticleSet empty;
  EXPECT_NO_THROW(empty.reorder(std::vector<std::size_t>{}));
  EXPECT_THROW(empty.reorder(std::vector<std::size_t>{0}), InputError);
}

TEST(ParticleSet, CheckConsistentNamesTheFieldOutOfStep) {
  const ParticleSet good = make_set(6);
  EXPECT_NO_THROW(good.check_consistent());
  auto expect_names = [](const ParticleSet& s, const std::string& field) {
    try {
      s.check_consistent();
      ADD_FAILURE() << "no InputError for field " << field;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("field " + field + " has"), std::string::npos) << e.what();
    }
  };
  {
    ParticleSet s = good;
    s.position.pop_back();
    expect_names(s, "position");
  }
  {
    ParticleSet s = good;
    s.velocity.emplace_back(0, 0);
    expect_names(s, "velocity");
  }
  {
    ParticleSet s = good;
    s.pressure.pop_back();
    expect_names(s, "pressure");
  }
  {
    ParticleSet s = good;
    s.pressure_other.pop_back();
    expect_names(s, "pressure_other");
  }
  {
    ParticleSet s = good;
    s.phase.push_back(0);
    expect_names(s, "phase");
  }
  {
    ParticleSet s = good;
    s.kind.pop_back();
    expect_names(s, "kind");
  }
  {
    ParticleSet s = good;
    s.flags.clear();
    expect_names(s, "flags");
  }
  {
    ParticleSet s = good;
    s.id.pop_back();  // id is the reference length: every other field is then reported first
    EXPECT_THROW(s.check_consistent(), InputError);
  }
}

TEST(ParticleSet, IdsStayUniqueWhenAddingAfterAReorder) {
  ParticleSet s = make_set(3);
  s.reorder(std::vector<std::size_t>{2, 0, 1});  // ids now 2, 0, 1
  s.add(Vec2(0, 0), Vec2(0, 0), 0, Kind::fluid);
  s.resize(5);
  std::vector<std::int64_t> ids = s.id;
  std::sort(ids.begin(), ids.end());
  EXPECT_EQ(std::adjacent_find(ids.begin(), ids.end()), ids.end()) << "duplicate id";
}

}  // namespace
}  // namespace mlpgr
