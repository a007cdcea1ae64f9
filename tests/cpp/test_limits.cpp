#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "rrnn/error.hpp"
#include "rrnn/limits.hpp"

namespace {

using rrnn::Limits;

const double kInf = std::numeric_limits<double>::infinity();

// The paper's circle limits (section 5.1), k = 0..5, for a 7-joint arm.
Limits circle_limits() { return Limits::symmetric(7, {2, 0.2, 0.1, 0.1, 0.2, 0.2}); }

const std::vector<std::string> kIiwa = {"iiwa_joint_1", "iiwa_joint_2", "iiwa_joint_3",
                                        "iiwa_joint_4", "iiwa_joint_5", "iiwa_joint_6",
                                        "iiwa_joint_7"};

// Runs validate() and returns the message, or "" if it did not throw.
std::string message(const Limits& l, int n, int orders,
                    const std::vector<std::string>& names = {}) {
  try {
    l.validate(n, orders, names);
  } catch (const rrnn::Error& e) {
    return e.what();
  }
  return "";
}

TEST(Limits, DefaultIsEmpty) {
  Limits l;
  EXPECT_EQ(l.orders(), -1);
  EXPECT_EQ(l.n_joints(), 0);
  EXPECT_EQ(l.to_string(), "Limits: empty (no orders)");
}

TEST(Limits, ConstructorGivesInfiniteBoundsThatValidate) {
  Limits l(7, 5);
  EXPECT_EQ(l.orders(), 5);
  EXPECT_EQ(l.n_joints(), 7);
  ASSERT_EQ(l.lower.size(), 6u);
  ASSERT_EQ(l.upper.size(), 6u);
  for (int k = 0; k <= 5; ++k) {
    EXPECT_EQ(l.lower[k].size(), 7);
    EXPECT_TRUE((l.lower[k].array() == -kInf).all());
    EXPECT_TRUE((l.upper[k].array() == kInf).all());
  }
  EXPECT_NO_THROW(l.validate(7, 5));
}

TEST(Limits, ConstructorRejectsNegativeSizes) {
  EXPECT_THROW(Limits(-1, 2), rrnn::Error);
  EXPECT_THROW(Limits(3, -1), rrnn::Error);
  EXPECT_NO_THROW(Limits(3, 0));
}

TEST(Limits, SymmetricBuildsMinusPlusBound) {
  const std::vector<double> b = {2, 0.2, 0.1, 0.1, 0.2, 0.2};
  Limits l = Limits::symmetric(7, b);
  ASSERT_EQ(l.orders(), 5);
  ASSERT_EQ(l.n_joints(), 7);
  for (int k = 0; k <= 5; ++k)
    for (int j = 0; j < 7; ++j) {
      EXPECT_EQ(l.lower[k](j), -b[k]);
      EXPECT_EQ(l.upper[k](j), b[k]);
    }
  EXPECT_NO_THROW(l.validate(7, 5, kIiwa));
}

TEST(Limits, SymmetricAllowsInfinityAndZero) {
  Limits l = Limits::symmetric(2, {kInf, 0.5, 0});
  EXPECT_EQ(l.lower[0](1), -kInf);
  EXPECT_EQ(l.upper[0](1), kInf);
  EXPECT_EQ(l.upper[2](0), 0);
  EXPECT_NO_THROW(l.validate(2, 2));
}

TEST(Limits, SymmetricRejectsNegativeNanAndEmpty) {
  try {
    Limits::symmetric(3, {2, 0.2, -0.1});
    FAIL() << "no throw";
  } catch (const rrnn::Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("order 2 (acceleration)"), std::string::npos) << m;
    EXPECT_NE(m.find("-0.1 rad/s^2"), std::string::npos) << m;
  }
  EXPECT_THROW(Limits::symmetric(3, {2, std::nan("")}), rrnn::Error);
  EXPECT_THROW(Limits::symmetric(3, {}), rrnn::Error);
}

TEST(Limits, ValidateRejectsWrongNumberOfOrders) {
  Limits l = circle_limits();
  const std::string m = message(l, 7, 4);
  EXPECT_NE(m.find("expected 5 lower-bound vectors (orders 0..4), got 6"), std::string::npos) << m;

  Limits l2 = circle_limits();
  l2.upper.pop_back();
  const std::string m2 = message(l2, 7, 5);
  EXPECT_NE(m2.find("expected 6 upper-bound vectors (orders 0..5), got 5"), std::string::npos)
      << m2;
}

TEST(Limits, ValidateRejectsWrongJointCount) {
  Limits l = circle_limits();
  l.lower[2] = Eigen::VectorXd::Constant(6, -0.1);
  const std::string m = message(l, 7, 5);
  EXPECT_NE(m.find("order 2 (acceleration)"), std::string::npos) << m;
  EXPECT_NE(m.find("expected 7 lower bounds (one per joint), got 6"), std::string::npos) << m;

  Limits l2 = circle_limits();
  l2.upper[4] = Eigen::VectorXd::Constant(8, 0.2);
  const std::string m2 = message(l2, 7, 5);
  EXPECT_NE(m2.find("order 4 (snap)"), std::string::npos) << m2;
  EXPECT_NE(m2.find("expected 7 upper bounds (one per joint), got 8"), std::string::npos) << m2;

  EXPECT_FALSE(message(circle_limits(), 6, 5).empty());
}

TEST(Limits, ValidateRejectsNan) {
  Limits l = circle_limits();
  l.lower[3](1) = std::nan("");
  EXPECT_EQ(message(l, 7, 5), "rrnn: limits: order 3 (jerk), joint 2: lower bound is NaN");
  Limits l2 = circle_limits();
  l2.upper[0](6) = std::nan("");
  EXPECT_EQ(message(l2, 7, 5, kIiwa),
            "rrnn: limits: order 0 (angle), joint 7 (iiwa_joint_7): upper bound is NaN");
}

TEST(Limits, ValidateRejectsLowerAboveUpper) {
  Limits l = circle_limits();
  l.lower[2](3) = 0.5;
  EXPECT_EQ(message(l, 7, 5, kIiwa),
            "rrnn: limits: order 2 (acceleration), joint 4 (iiwa_joint_4): lower bound 0.5 "
            "rad/s^2 is above the upper bound 0.1 rad/s^2");
  // Without names the joint is numbered from 1, like the names.
  const std::string m = message(l, 7, 5);
  EXPECT_NE(m.find("order 2 (acceleration), joint 4: lower bound 0.5 rad/s^2"), std::string::npos)
      << m;
}

TEST(Limits, ValidateRequiresZeroInsideBoxesAboveOrderZero) {
  Limits l = circle_limits();
  l.lower[1](0) = 0.05;  // [0.05, 0.2] rad/s: the joint could never stop
  const std::string m = message(l, 7, 5);
  EXPECT_NE(m.find("order 1 (velocity), joint 1: lower bound 0.05 rad/s is above 0"),
            std::string::npos)
      << m;
  EXPECT_NE(m.find("cannot be held at rest"), std::string::npos) << m;

  Limits l2 = circle_limits();
  l2.upper[5](2) = -0.01;
  l2.lower[5](2) = -0.2;
  const std::string m2 = message(l2, 7, 5);
  EXPECT_NE(m2.find("order 5 (crackle), joint 3: upper bound -0.01 rad/s^5 is below 0"),
            std::string::npos)
      << m2;

  // The angle box need not contain 0 (a joint may range over [0.1, 2] rad).
  Limits l3 = circle_limits();
  l3.lower[0](4) = 0.1;
  EXPECT_NO_THROW(l3.validate(7, 5));
  // A box that only touches 0 still holds the joint at rest.
  Limits l4 = circle_limits();
  l4.lower[2](4) = 0;
  EXPECT_NO_THROW(l4.validate(7, 5));
}

TEST(Limits, ValidateInfiniteBounds) {
  Limits l = circle_limits();
  l.lower[3].setConstant(-kInf);
  l.upper[3].setConstant(kInf);
  EXPECT_NO_THROW(l.validate(7, 5));

  Limits l2 = circle_limits();
  l2.lower[0](1) = kInf;
  l2.upper[0](1) = kInf;
  const std::string m2 = message(l2, 7, 5);
  EXPECT_NE(m2.find("order 0 (angle), joint 2: lower bound is +inf rad"), std::string::npos) << m2;

  Limits l3 = circle_limits();
  l3.upper[1](5) = -kInf;
  l3.lower[1](5) = -kInf;
  const std::string m3 = message(l3, 7, 5);
  EXPECT_NE(m3.find("order 1 (velocity), joint 6: upper bound is -inf rad/s"), std::string::npos)
      << m3;
}

TEST(Limits, ValidateRejectsWrongNumberOfNames) {
  const std::string m = message(circle_limits(), 7, 5, {"a", "b"});
  EXPECT_NE(m.find("expected 7 joint names, got 2"), std::string::npos) << m;
}

TEST(Limits, ValidateZeroJoints) {
  Limits l(0, 3);
  EXPECT_NO_THROW(l.validate(0, 3));
}

TEST(Limits, OrderNamesAndUnits) {
  // Past crackle the names of the log's joint-state fields (d6, d7, …).
  const char* names[] = {"angle", "velocity", "acceleration", "jerk", "snap", "crackle", "d6"};
  for (int k = 0; k < 7; ++k) EXPECT_STREQ(rrnn::order_name(k), names[k]);
  EXPECT_STREQ(rrnn::order_name(7), "d7");
  EXPECT_STREQ(rrnn::order_name(12), "d12");
  EXPECT_EQ(rrnn::order_name(9), rrnn::order_name(9));  // static storage, stable pointer
  EXPECT_STREQ(rrnn::order_name(-1), "invalid order");
  EXPECT_EQ(rrnn::order_unit(0), "rad");
  EXPECT_EQ(rrnn::order_unit(1), "rad/s");
  EXPECT_EQ(rrnn::order_unit(2), "rad/s^2");
  EXPECT_EQ(rrnn::order_unit(5), "rad/s^5");
  EXPECT_EQ(rrnn::order_unit(11), "rad/s^11");
}

TEST(Limits, ToStringIsExactAndReadable) {
  Limits l = Limits::symmetric(2, {2, 0.1, kInf});
  l.upper[0](1) = 1.0 / 3.0;
  const std::string s = l.to_string();
  EXPECT_NE(s.find("Limits: 2 joints, orders 0..2"), std::string::npos) << s;
  EXPECT_NE(s.find("order 0 (angle, rad): lower [-2, -2], upper [2, 0.3333333333333333]"),
            std::string::npos)
      << s;
  EXPECT_NE(s.find("order 1 (velocity, rad/s): lower [-0.1, -0.1], upper [0.1, 0.1]"),
            std::string::npos)
      << s;
  EXPECT_NE(s.find("order 2 (acceleration, rad/s^2): lower [-inf, -inf], upper [inf, inf]"),
            std::string::npos)
      << s;
  EXPECT_EQ(std::stod("0.3333333333333333"), 1.0 / 3.0);  // the printed digits round-trip

  Limits broken = l;
  broken.upper.pop_back();
  EXPECT_NE(broken.to_string().find("upper missing"), std::string::npos);
}

}  // namespace

TEST(Error, CarriesTheFieldAtFault) {
  const rrnn::Error plain("no field");
  EXPECT_STREQ(plain.what(), "rrnn: no field");
  EXPECT_EQ(plain.field(), "");
  const rrnn::Error named("dt must be > 0", "dt");
  EXPECT_STREQ(named.what(), "rrnn: dt must be > 0");
  EXPECT_EQ(named.field(), "dt");
}

TEST(Error, ValidationNamesTheLimitsField) {
  Limits l(2, 1);
  l.lower[1](0) = 1.0;
  l.upper[1](0) = 0.5;
  try {
    l.validate(2, 1);
    FAIL() << "lower > upper accepted";
  } catch (const rrnn::Error& e) {
    EXPECT_EQ(e.field(), "limits");
  }
}
