// URDF loading: what the model reads, and that every failure names its culprit.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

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
      <joint name="free" type=")" +
                            type + R"("><parent link="a"/><child link="b"/></joint></robot>)";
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

// ---- a URDF that is not a tree, and inputs that are not files: refused at once, naming them

namespace tree {

const char* kHead = R"(<robot name="t">
  <link name="a"/><link name="b"/><link name="c"/><link name="tool0"/>
  <joint name="ab" type="revolute"><parent link="a"/><child link="b"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="bc" type="revolute"><parent link="b"/><child link="c"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="c_tool0" type="fixed"><parent link="c"/><child link="tool0"/></joint>
)";

std::string with(const std::string& extra) { return kHead + extra + "</robot>"; }

std::string joint(const std::string& name, const std::string& parent, const std::string& child) {
  return "<joint name='" + name + "' type='fixed'><parent link='" + parent + "'/><child link='" +
         child + "'/></joint>\n";
}

}  // namespace tree

TEST(RobotModelTree, LinkWithTwoParentsIsRefusedNamingItAndBothJoints) {
  const std::string xml = tree::with(tree::joint("a_c", "a", "c"));
  for (const std::string tip : {"", "tool0", "c"}) {
    const std::string msg = load_error(xml, "", tip);
    EXPECT_THAT(msg, HasSubstr("fixture.urdf: link 'c' has 2 parents")) << tip;
    EXPECT_THAT(msg, HasSubstr("joint 'a_c' from link 'a'")) << tip;
    EXPECT_THAT(msg, HasSubstr("joint 'bc' from link 'b'")) << tip;
    EXPECT_THAT(msg, HasSubstr("a URDF is a tree")) << tip;
  }
}

TEST(RobotModelTree, ExtraJointFromTheTipBackUpTheChainIsRefusedAtOnce) {
  // tool0 back to b: the walk up from tool0 used to circle c -> b -> tool0 -> c ... while its
  // joint list grew without end (3.3 GB in 12 s through `rrnn info --tip tool0`).
  for (const std::string back : {"b", "a", "c"}) {
    const std::string xml = tree::with(tree::joint("tool0_back", "tool0", back));
    const auto start = std::chrono::steady_clock::now();
    const std::string msg = load_error(xml, "", "tool0");
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_LT(seconds, 1.0) << back;
    if (back == "a") {
      // The root given a parent: urdfdom itself finds no root.
      EXPECT_THAT(msg, HasSubstr("not a valid URDF")) << msg;
      continue;
    }
    EXPECT_THAT(msg, HasSubstr("link '" + back + "' has 2 parents")) << msg;
    EXPECT_THAT(msg, HasSubstr("joint 'tool0_back' from link 'tool0'")) << msg;
  }
}

TEST(RobotModelTree, RingOfLinksBesideTheTreeIsRefusedNamingItsLinks) {
  // Every link of the ring has one parent, so neither urdfdom nor the two-parent check sees it.
  const std::string xml = std::string(tree::kHead) +
                          "<link name='p'/><link name='q'/><link name='r'/>" +
                          tree::joint("pq", "p", "q") + tree::joint("qr", "q", "r") +
                          tree::joint("rp", "r", "p") + "</robot>";
  for (const std::string tip : {"p", "tool0"}) {
    const std::string msg = load_error(xml, "", tip);
    EXPECT_THAT(msg, HasSubstr("is its own ancestor")) << msg;
    EXPECT_THAT(msg, HasSubstr("'p'")) << msg;
    EXPECT_THAT(msg, HasSubstr("'q'")) << msg;
    EXPECT_THAT(msg, HasSubstr("'r'")) << msg;
  }
}

TEST(RobotModelTree, JointFromALinkToItselfIsRefused) {
  const std::string msg = load_error(tree::with(tree::joint("self", "c", "c")), "", "tool0");
  EXPECT_THAT(msg, HasSubstr("fixture.urdf: "));
  EXPECT_THAT(msg, HasSubstr("'c'"));
  EXPECT_THAT(msg, ::testing::AnyOf(HasSubstr("to itself"), HasSubstr("2 parents"),
                                    HasSubstr("own ancestor")));
}

TEST(RobotModelTree, TheShippedTreeAndBranchesStillLoad) {
  EXPECT_EQ(rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf").n_joints(), 7);
  // A branch (c has two children) is a tree: the tip picks the chain.
  const std::string xml = tree::with("<link name='side'/>" + tree::joint("c_side", "c", "side"));
  EXPECT_EQ(rrnn::RobotModel::from_urdf_string(xml, "", "tool0").n_joints(), 2);
}

TEST(RobotModel, JointTypesGiveTheUnits) {
  const char* xml = R"(<robot name="p">
  <link name="a"/><link name="b"/><link name="c"/><link name="d"/>
  <joint name="ab" type="revolute"><parent link="a"/><child link="b"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="bc" type="prismatic"><parent link="b"/><child link="c"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.3" velocity="0.2" effort="1"/></joint>
  <joint name="cd" type="continuous"><parent link="c"/><child link="d"/>
    <axis xyz="0 1 0"/></joint>
</robot>)";
  const auto m = rrnn::RobotModel::from_urdf_string(xml);
  EXPECT_EQ(m.joint_types(), (std::vector<std::string>{"revolute", "prismatic", "continuous"}));
  EXPECT_EQ(m.position_upper()(1), 0.3);  // m
}

TEST(RobotModelFile, DevicesPipesDirectoriesAndHugeFilesAreRefusedBeforeReading) {
  auto file_error = [](const std::string& path) -> std::string {
    try {
      rrnn::RobotModel::from_urdf_file(path);
    } catch (const rrnn::Error& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_THAT(file_error("/dev/zero"), HasSubstr("/dev/zero: URDF file is not a regular file"));
  EXPECT_THAT(file_error("/dev/null"), HasSubstr("not a regular file"));
  const std::string dir = testing::TempDir() + "/rrnn_urdf_" + std::to_string(getpid());
  ASSERT_EQ(std::system(("rm -rf '" + dir + "' && mkdir -p '" + dir + "'").c_str()), 0);
  EXPECT_THAT(file_error(dir), HasSubstr("is a directory"));
  // A FIFO without a writer: opening it would block for ever.
  ASSERT_EQ(mkfifo((dir + "/pipe.urdf").c_str(), 0600), 0);
  EXPECT_THAT(file_error(dir + "/pipe.urdf"), HasSubstr("not a regular file"));
  // 64 MiB + 1 byte, sparse: refused from its size, nothing read.
  ASSERT_EQ(truncate((dir + "/huge.urdf").c_str(), 0), -1);  // absent yet
  ASSERT_EQ(std::system(("truncate -s 67108865 '" + dir + "/huge.urdf'").c_str()), 0);
  EXPECT_THAT(file_error(dir + "/huge.urdf"),
              HasSubstr("67108865 bytes, above the limit of 67108864 bytes (64 MiB)"));
  std::system(("rm -rf '" + dir + "'").c_str());
}
