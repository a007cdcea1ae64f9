#include "rrnn/robot_model.hpp"

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <regex>
#include <sstream>

#include "rrnn/error.hpp"

namespace rrnn {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// A URDF is read whole into memory; the shipped iiwa's is 3.4 KB.
constexpr std::uintmax_t kMaxUrdfBytes = std::uintmax_t(64) << 20;

// urdfdom reports why a parse failed only through console_bridge; capture those lines so the
// exception can carry them instead of leaving them on stderr.
class CapturingHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN) {
      if (!messages.empty()) messages += "; ";
      messages += text;
    }
  }
  std::string messages;
};

/// `<!-- rrnn:NAME v1 v2 ... -->` comments: named configurations of the moving joints.
std::map<std::string, Eigen::VectorXd> parse_reference_configurations(const std::string& xml,
                                                                      const std::string& source,
                                                                      int n_joints) {
  std::map<std::string, Eigen::VectorXd> out;
  static const std::regex comment(R"(<!--\s*rrnn:([A-Za-z0-9_]+)\s+([^<>]*?)\s*-->)");
  for (auto it = std::sregex_iterator(xml.begin(), xml.end(), comment);
       it != std::sregex_iterator(); ++it) {
    const std::string name = (*it)[1];
    std::istringstream values((*it)[2]);
    std::vector<double> q;
    std::string token;
    while (values >> token) {
      char* end = nullptr;
      const double v = std::strtod(token.c_str(), &end);
      if (end == token.c_str() || *end != '\0' || !std::isfinite(v)) {
        throw Error(source + ": reference configuration '" + name + "': '" + token +
                        "' is not a finite number",
                    "urdf");
      }
      q.push_back(v);
    }
    if (static_cast<int>(q.size()) != n_joints) {
      throw Error(source + ": reference configuration '" + name + "' has " +
                      std::to_string(q.size()) + " values, the chain has " +
                      std::to_string(n_joints) + " moving joints",
                  "urdf");
    }
    out[name] = Eigen::Map<Eigen::VectorXd>(q.data(), n_joints);
  }
  return out;
}

std::mutex& parse_mutex() {
  static std::mutex m;
  return m;
}

urdf::ModelInterfaceSharedPtr parse(const std::string& xml, const std::string& source) {
  std::lock_guard<std::mutex> lock(parse_mutex());
  CapturingHandler handler;
  console_bridge::OutputHandler* previous = console_bridge::getOutputHandler();
  console_bridge::LogLevel previous_level = console_bridge::getLogLevel();
  console_bridge::useOutputHandler(&handler);
  console_bridge::setLogLevel(console_bridge::CONSOLE_BRIDGE_LOG_WARN);
  urdf::ModelInterfaceSharedPtr model;
  try {
    model = urdf::parseURDF(xml);
  } catch (const std::exception& e) {
    handler.messages += e.what();
  }
  console_bridge::useOutputHandler(previous);
  console_bridge::setLogLevel(previous_level);
  if (!model) {
    throw Error(source + ": not a valid URDF (malformed XML or missing required elements)" +
                    (handler.messages.empty() ? std::string() : ": " + handler.messages),
                "urdf");
  }
  return model;
}

KDL::Vector to_kdl(const urdf::Vector3& v) { return KDL::Vector(v.x, v.y, v.z); }

KDL::Frame to_kdl(const urdf::Pose& p) {
  return KDL::Frame(
      KDL::Rotation::Quaternion(p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w),
      to_kdl(p.position));
}

const char* joint_type_name(int type) {
  switch (type) {
    case urdf::Joint::REVOLUTE:
      return "revolute";
    case urdf::Joint::CONTINUOUS:
      return "continuous";
    case urdf::Joint::PRISMATIC:
      return "prismatic";
    case urdf::Joint::FLOATING:
      return "floating";
    case urdf::Joint::PLANAR:
      return "planar";
    case urdf::Joint::FIXED:
      return "fixed";
    default:
      return "unknown";
  }
}

std::string link_list(const std::vector<urdf::LinkSharedPtr>& links) {
  std::string s;
  for (const auto& l : links) s += (s.empty() ? "'" : ", '") + l->name + "'";
  return s;
}

// urdfdom links a link to the parent of every joint naming it as child, the last one (by joint
// name) as its parent, and takes any link no joint names as child for the root: a link with two
// parents or a ring of links is accepted, and the walk from a tip through such a ring never ends.
// So the joints are checked to form a tree before any walk.
void require_tree(const urdf::ModelInterface& model, const std::string& source) {
  std::map<std::string, std::vector<urdf::JointConstSharedPtr>> parents;  // child link -> joints
  for (const auto& [name, joint] : model.joints_) {
    if (joint->child_link_name == joint->parent_link_name) {
      throw Error(source + ": joint '" + name + "' connects link '" + joint->child_link_name +
                  "' to itself; a URDF is a tree");
    }
    parents[joint->child_link_name].push_back(joint);
  }
  for (const auto& [link, joints] : parents) {
    if (joints.size() < 2) continue;
    std::string list;
    for (const auto& j : joints) {
      list += (list.empty() ? "" : ", ") +
              ("joint '" + j->name + "' from link '" + j->parent_link_name + "'");
    }
    throw Error(source + ": link '" + link + "' has " + std::to_string(joints.size()) +
                " parents (" + list +
                "); a URDF is a tree, every link but the root has one "
                "parent joint");
  }
  // One parent each: following parents from any link either reaches a link without one or
  // comes back to a link already met (a ring). Each link is walked from at most once.
  std::map<std::string, int> state;  // 1: on the current walk, 2: reaches a link without parent
  for (const auto& [start, unused] : parents) {
    std::vector<std::string> walk;
    std::string link = start;
    while (state[link] == 0) {
      state[link] = 1;
      walk.push_back(link);
      const auto up = parents.find(link);
      if (up == parents.end()) break;
      link = up->second.front()->parent_link_name;
      if (state[link] == 1) {
        std::string ring;
        const auto first = std::find(walk.begin(), walk.end(), link);
        for (auto it = first; it != walk.end(); ++it) ring += "'" + *it + "' -> ";
        throw Error(source + ": link '" + link + "' is its own ancestor (from child to parent: " +
                    ring + "'" + link + "'); a URDF is a tree");
      }
    }
    for (const auto& l : walk) state[l] = 2;
  }
}

void collect_leaves(const urdf::LinkConstSharedPtr& link, std::vector<urdf::LinkSharedPtr>& out) {
  if (link->child_links.empty()) {
    out.push_back(std::const_pointer_cast<urdf::Link>(link));
    return;
  }
  for (const auto& c : link->child_links) collect_leaves(c, out);
}

}  // namespace

RobotModel RobotModel::from_urdf_file(const std::string& path, const std::string& base,
                                      const std::string& tip) {
  // Bounded before it is read: a device (/dev/zero), a pipe or a huge file would otherwise be
  // read into memory until it is full.
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (!ec && std::filesystem::is_directory(status))
    throw Error(path + ": URDF file is a directory");
  if (!ec && !std::filesystem::is_regular_file(status)) {
    throw Error(path +
                ": URDF file is not a regular file (a device, pipe or socket, whose size "
                "is unknown and may be endless); give a file");
  }
  if (!ec) {
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    if (!ec && size > kMaxUrdfBytes) {
      throw Error(path + ": URDF file is " + std::to_string(size) + " bytes, above the limit of " +
                  std::to_string(kMaxUrdfBytes) + " bytes (64 MiB) for a URDF file");
    }
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open URDF file (missing or unreadable)", "urdf");
  std::string xml;
  char buffer[1 << 16];
  while (in.read(buffer, sizeof buffer) || in.gcount() > 0) {
    xml.append(buffer, static_cast<std::size_t>(in.gcount()));
    if (xml.size() > kMaxUrdfBytes) {  // grew while it was read
      throw Error(path + ": URDF file grew above the limit of " + std::to_string(kMaxUrdfBytes) +
                  " bytes (64 MiB) while it was read");
    }
  }
  return from_urdf_string(xml, base, tip, path);
}

RobotModel RobotModel::from_urdf_string(const std::string& xml, const std::string& base,
                                        const std::string& tip, const std::string& source) {
  urdf::ModelInterfaceSharedPtr urdf_model = parse(xml, source);
  require_tree(*urdf_model, source);

  urdf::LinkConstSharedPtr base_link =
      base.empty() ? urdf_model->getRoot() : urdf_model->getLink(base);
  if (!base_link) throw Error(source + ": unknown base link '" + base + "'", "base");

  urdf::LinkConstSharedPtr tip_link;
  if (tip.empty()) {
    std::vector<urdf::LinkSharedPtr> leaves;
    collect_leaves(base_link, leaves);
    if (leaves.size() != 1) {
      throw Error(source + ": the tree branches below base link '" + base_link->name +
                      "' into leaves " + link_list(leaves) + "; name the tip link",
                  "urdf");
    }
    tip_link = leaves.front();
  } else {
    tip_link = urdf_model->getLink(tip);
    if (!tip_link) throw Error(source + ": unknown tip link '" + tip + "'", "tip");
  }

  // Walk up from the tip: in a tree the path to the base is unique, so no branch can sit on it.
  std::vector<urdf::JointConstSharedPtr> joints;
  for (urdf::LinkConstSharedPtr l = tip_link; l->name != base_link->name;) {
    urdf::LinkConstSharedPtr parent = l->getParent();
    if (!parent || !l->parent_joint) {
      throw Error(source + ": base link '" + base_link->name + "' and tip link '" + tip_link->name +
                      "' are not connected (the tip is not below the base)",
                  "tip");
    }
    joints.push_back(l->parent_joint);
    l = parent;
  }
  std::reverse(joints.begin(), joints.end());

  RobotModel m;
  m.name_ = urdf_model->getName();
  m.base_ = base_link->name;
  m.tip_ = tip_link->name;
  m.source_ = source;
  m.urdf_ = xml;
  m.link_names_.push_back(m.base_);
  std::vector<double> lo, hi, vel;
  for (const auto& j : joints) {
    const KDL::Frame origin = to_kdl(j->parent_to_joint_origin_transform);
    const KDL::Vector axis = origin.M * to_kdl(j->axis);
    KDL::Joint kdl_joint;
    double lower = -kInf, upper = kInf, velocity = kInf;
    switch (j->type) {
      case urdf::Joint::FIXED:
        kdl_joint = KDL::Joint(j->name, KDL::Joint::Fixed);
        break;
      case urdf::Joint::REVOLUTE:
      case urdf::Joint::CONTINUOUS:
      case urdf::Joint::PRISMATIC: {
        if (j->axis.x == 0 && j->axis.y == 0 && j->axis.z == 0) {
          throw Error(source + ": joint '" + j->name + "' has a zero axis", "urdf");
        }
        const bool prismatic = j->type == urdf::Joint::PRISMATIC;
        kdl_joint = KDL::Joint(j->name, origin.p, axis,
                               prismatic ? KDL::Joint::TransAxis : KDL::Joint::RotAxis);
        if (j->limits) {
          if (j->type != urdf::Joint::CONTINUOUS) {
            lower = j->limits->lower;
            upper = j->limits->upper;
            if (!(lower <= upper)) {
              throw Error(source + ": joint '" + j->name + "' has lower limit " +
                              std::to_string(lower) + " above upper limit " + std::to_string(upper),
                          "urdf");
            }
          }
          // URDF has no way to say "unlimited"; a zero velocity would freeze the joint, so it is
          // read as "not given". A negative one is a typo, not a wish.
          if (!(j->limits->velocity >= 0)) {
            throw Error(source + ": joint '" + j->name + "' has velocity limit " +
                            std::to_string(j->limits->velocity) +
                            " rad/s (or m/s); it must be >= 0",
                        "urdf");
          }
          if (j->limits->velocity > 0) velocity = j->limits->velocity;
        }
        lo.push_back(lower);
        hi.push_back(upper);
        vel.push_back(velocity);
        m.joint_names_.push_back(j->name);
        m.joint_types_.push_back(joint_type_name(j->type));
        break;
      }
      default:
        throw Error(source + ": joint '" + j->name + "' is of type " + joint_type_name(j->type) +
                        ", which is not supported (only revolute, continuous, prismatic and fixed)",
                    "urdf");
    }
    m.chain_.addSegment(KDL::Segment(j->child_link_name, kdl_joint, origin));
    m.link_names_.push_back(j->child_link_name);
  }
  if (m.joint_names_.empty()) {
    throw Error(source + ": no moving joint between base link '" + m.base_ + "' and tip link '" +
                    m.tip_ + "'",
                "tip");
  }
  m.position_lower_ = Eigen::Map<Eigen::VectorXd>(lo.data(), lo.size());
  m.position_upper_ = Eigen::Map<Eigen::VectorXd>(hi.data(), hi.size());
  m.velocity_limit_ = Eigen::Map<Eigen::VectorXd>(vel.data(), vel.size());
  m.reference_configurations_ = parse_reference_configurations(xml, source, m.n_joints());
  if (m.reference_configurations_.count("home") == 0) {
    Eigen::VectorXd home(m.n_joints());
    for (int j = 0; j < m.n_joints(); ++j) {
      const bool bounded = std::isfinite(lo[j]) && std::isfinite(hi[j]);
      home(j) = bounded ? 0.5 * (lo[j] + hi[j]) : 0.0;
    }
    m.reference_configurations_["home"] = home;
  }
  return m;
}

std::string RobotModel::to_string() const {
  std::ostringstream s;
  s << "RobotModel(name='" << name_ << "', source='" << source_ << "', base='" << base_
    << "', tip='" << tip_ << "', joints=" << n_joints() << ")";
  return s.str();
}

}  // namespace rrnn
