// URDF loading: what the model reads, and that every failure names its culprit.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "rrnn/error.hpp"
#include "rrnn/robot_model.hpp"

namespace {

using ::testing::HasSubstr;

std::string load_error(const std::string& xml, const std::string& base = "",
                       const std::string& tip = "") {
  try {
    rrnn::RobotModel::from_urdf_string(xml, base, tip, "fixture.urdf");
  } catch (const rrnn::Error& e) {
    return e.what();
  }
  return "";
}

const char* kChain = R"(<robot name="c">
  <link name="a"/><link name="b"/><link name="c"/>
  <joint name="ab" type="revolute"><parent link="a"/><child link="b"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="bc" type="revolute"><parent link="b"/><child link="c"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>)";

TEST(RobotModel, Iiwa14NamesAndLimits) {
  auto m = rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf");
  ASSERT_EQ(m.n_joints(), 7);
  EXPECT_EQ(m.base_link(), "iiwa_link_0");
  EXPECT_EQ(m.tip_link(), "iiwa_link_ee");
  EXPECT_EQ(m.joint_names()[0], "iiwa_joint_1");
  EXPECT_EQ(m.joint_names()[6], "iiwa_joint_7");
  const double deg = 3.14159265358979323846 / 180;
  const double pos[7] = {170, 120, 170, 120, 170, 120, 175};
  const double vel[7] = {85, 85, 100, 75, 130, 135, 135};
  for (int j = 0; j < 7; ++j) {
    EXPECT_NEAR(m.position_upper()[j], pos[j] * deg, 1e-15);
    EXPECT_NEAR(m.position_lower()[j], -pos[j] * deg, 1e-15);
    EXPECT_NEAR(m.velocity_limit()[j], vel[j] * deg, 1e-15);
  }
}

TEST(RobotModel, BaseAndTipSelectASubChain) {
  auto m = rrnn::RobotModel::from_urdf_string(kChain, "b", "c");
  EXPECT_EQ(m.n_joints(), 1);
  EXPECT_EQ(m.joint_names()[0], "bc");
}

TEST(RobotModel, MissingFile) {
  try {
    rrnn::RobotModel::from_urdf_file("/nonexistent/robot.urdf");
    FAIL();
  } catch (const rrnn::Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("/nonexistent/robot.urdf"));
    EXPECT_THAT(e.what(), HasSubstr("cannot open"));
  }
}

TEST(RobotModel, MalformedXml) {
  EXPECT_THAT(load_error("<robot name='x'><link name='a'></robot"), HasSubstr("fixture.urdf"));
  EXPECT_THAT(load_error("<robot name='x'><link name='a'></robot"), HasSubstr("not a valid URDF"));
}

TEST(RobotModel, UnknownLinks) {
  EXPECT_THAT(load_error(kChain, "nope"), HasSubstr("unknown base link 'nope'"));
  EXPECT_THAT(load_error(kChain, "", "nada"), HasSubstr("unknown tip link 'nada'"));
}

TEST(RobotModel, BaseAndTipNotConnected) {
  EXPECT_THAT(load_error(kChain, "c", "a"), HasSubstr("not connected"));
}

TEST(RobotModel, UnsupportedJointTypes) {
  for (const std::string type : {"floating", "planar"}) {
    const std::string xml = R"(<robot name="f"><link name="a"/><link name="b"/>
      <joint name="free" type=")" + type + R"("><parent link="a"/><child link="b"/></joint></robot>)";
    const std::string msg = load_error(xml);
    EXPECT_THAT(msg, HasSubstr("'free'"));
    EXPECT_THAT(msg, HasSubstr(type));
    EXPECT_THAT(msg, HasSubstr("not supported"));
  }
}

TEST(RobotModel, BranchingNeedsATip) {
  const char* xml = R"(<robot name="y"><link name="a"/><link name="l"/><link name="r"/>
    <joint name="al" type="continuous"><parent link="a"/><child link="l"/><axis xyz="0 0 1"/></joint>
    <joint name="ar" type="continuous"><parent link="a"/><child link="r"/><axis xyz="0 0 1"/></joint>
    </robot>)";
  const std::string msg = load_error(xml);
  EXPECT_THAT(msg, HasSubstr("branches"));
  EXPECT_THAT(msg, HasSubstr("'l'"));
  EXPECT_THAT(msg, HasSubstr("'r'"));
  EXPECT_EQ(rrnn::RobotModel::from_urdf_string(xml, "", "r").n_joints(), 1);
}

}  // namespace
