// Contact-time kernel: analytic cases, the degenerate ones, and agreement with a
// long-double evaluation of the textbook root where cancellation would hurt.
#include "fractal/contact_time.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace fractal {
namespace {

TEST(ContactTime, HeadOn) {
  // Centres 3 apart closing at speed 1: surfaces meet after 2.
  EXPECT_DOUBLE_EQ(contact_time({3.0, 0.0}, {-1.0, 0.0}), 2.0);
  EXPECT_DOUBLE_EQ(contact_time({0.0, -5.0}, {0.0, 2.0}), 2.0);
}

TEST(ContactTime, GrazingWithImpactParameterJustBelowOne) {
  const double b = 1.0 - 1e-12;
  const double t = contact_time({10.0, b}, {-1.0, 0.0});
  ASSERT_NE(t, kNever);
  // |(10 - t, b)| = 1  =>  t = 10 - sqrt(1 - b^2), evaluated in long double
  const long double lb = b;
  EXPECT_NEAR(t, static_cast<double>(10.0L - std::sqrt((1.0L - lb) * (1.0L + lb))), 1e-13);
}

TEST(ContactTime, MissWithImpactParameterJustAboveOne) {
  EXPECT_EQ(contact_time({10.0, 1.0 + 1e-12}, {-1.0, 0.0}), kNever);
}

TEST(ContactTime, TangentPathTouchesAtClosestApproach) {
  const double t = contact_time({10.0, 1.0}, {-1.0, 0.0});
  EXPECT_NEAR(t, 10.0, 1e-6);
}

TEST(ContactTime, RecedingNeverTouches) {
  EXPECT_EQ(contact_time({3.0, 0.0}, {1.0, 0.0}), kNever);
  EXPECT_EQ(contact_time({3.0, 0.0}, {0.0, 1.0}), kNever);  // b = 0: moving sideways
}

TEST(ContactTime, TouchingOrOverlappingApproachingIsNow) {
  EXPECT_EQ(contact_time({1.0, 0.0}, {-1.0, 0.0}), 0.0);
  EXPECT_EQ(contact_time({0.999999, 0.0}, {-1.0, 0.3}), 0.0);
}

TEST(ContactTime, TouchingButRecedingIsNever) {
  EXPECT_EQ(contact_time({1.0, 0.0}, {1.0, 0.0}), kNever);
  EXPECT_EQ(contact_time({1.0 - 1e-15, 0.0}, {1e-9, 0.0}), kNever);
}

TEST(ContactTime, EqualVelocitiesNeverTouch) {
  EXPECT_EQ(contact_time({3.0, 0.0}, {0.0, 0.0}), kNever);
  EXPECT_EQ(contact_time({1.0, 0.0}, {0.0, 0.0}), kNever);
}

TEST(ContactTime, StableFormAgreesWithLongDoubleOverGrazingToHeadOn) {
  // Impact parameters from head-on to 1 - 1e-13; closer to 1 the input itself (rounded to
  // 1e-16) no longer determines the time to 1e-12.
  for (int k = 0; k <= 52; ++k) {
    const double b = 1.0 - std::pow(10.0, -0.25 * k);
    const double x = 1e3, speed = 1e-3;
    const double t = contact_time({x, b}, {-speed, 0.0});
    ASSERT_NE(t, kNever) << "b=" << b;
    // Reference: the smaller root in long double, its discriminant as a - (r x u)^2 so that
    // the reference itself does not cancel.
    const long double rx = x, ry = b, ux = -speed;
    const long double bb = rx * ux, aa = ux * ux, cross = -ry * ux;
    const long double exact = (-bb - std::sqrt(aa - cross * cross)) / aa;
    EXPECT_NEAR(t, static_cast<double>(exact), 1e-12 * static_cast<double>(exact)) << "b=" << b;
  }
}

TEST(OverlapEntryTime, OverlappingIsZeroEvenWhenReceding) {
  EXPECT_EQ(overlap_entry_time({1.0, 0.0}, {1.0, 0.0}, 2.0), 0.0);
  EXPECT_DOUBLE_EQ(overlap_entry_time({5.0, 0.0}, {-1.0, 0.0}, 2.0), 3.0);
  EXPECT_EQ(overlap_entry_time({5.0, 0.0}, {1.0, 0.0}, 2.0), kNever);
}

}  // namespace
}  // namespace fractal
