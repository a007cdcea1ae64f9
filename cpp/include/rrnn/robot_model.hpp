#pragma once
#include <Eigen/Core>
#include <kdl/chain.hpp>
#include <map>
#include <string>
#include <vector>

namespace rrnn {

/// Kinematic chain from a base link to a tip link, read from a URDF. Immutable after loading: one
/// model may be shared by many `Kinematics` workspaces (and threads).
class RobotModel {
 public:
  /// Loads `path`. `base` defaults to the URDF's root link, `tip` to the single leaf link below the
  /// base. Throws rrnn::Error naming the file and the link or joint at fault.
  static RobotModel from_urdf_file(const std::string& path, const std::string& base = "",
                                   const std::string& tip = "");
  /// Same, from the XML text itself; `source` names it in error messages.
  static RobotModel from_urdf_string(const std::string& xml, const std::string& base = "",
                                     const std::string& tip = "",
                                     const std::string& source = "<urdf string>");

  int n_joints() const { return static_cast<int>(joint_names_.size()); }
  const std::string& name() const { return name_; }
  const std::string& base_link() const { return base_; }
  const std::string& tip_link() const { return tip_; }
  const std::string& source() const { return source_; }
  /// Names of the moving joints from base to tip (fixed joints are folded into the frames).
  const std::vector<std::string>& joint_names() const { return joint_names_; }
  /// Type of every moving joint, base to tip: "revolute", "continuous" or "prismatic". Its
  /// quantities are in rad, rad/s, ... (revolute, continuous) or m, m/s, ... (prismatic).
  const std::vector<std::string>& joint_types() const { return joint_types_; }
  /// The base link followed by the child link of every joint (fixed included) up to the tip.
  const std::vector<std::string>& link_names() const { return link_names_; }
  /// Position limits in rad (revolute) or m (prismatic); ±infinity for continuous joints.
  const Eigen::VectorXd& position_lower() const { return position_lower_; }
  const Eigen::VectorXd& position_upper() const { return position_upper_; }
  /// Symmetric velocity limit in rad/s or m/s; +infinity where the URDF gives none (0 or absent).
  const Eigen::VectorXd& velocity_limit() const { return velocity_limit_; }
  const KDL::Chain& chain() const { return chain_; }
  /// The URDF text the model was built from (stored so logs can embed the exact robot).
  const std::string& urdf() const { return urdf_; }
  /// Named joint configurations shipped with the model (pinocchio's referenceConfigurations),
  /// read from URDF comments of the form `<!-- rrnn:NAME q1 q2 ... -->` (rad or m, one value per
  /// moving joint). Always holds "home": from the URDF if given there, else each joint at the
  /// middle of its position limits (0 where a joint is unbounded).
  const std::map<std::string, Eigen::VectorXd>& reference_configurations() const {
    return reference_configurations_;
  }
  /// reference_configurations().at("home").
  const Eigen::VectorXd& home() const { return reference_configurations_.at("home"); }
  std::string to_string() const;

 private:
  RobotModel() = default;
  std::string name_, base_, tip_, source_, urdf_;
  std::vector<std::string> joint_names_, joint_types_, link_names_;
  Eigen::VectorXd position_lower_, position_upper_, velocity_limit_;
  KDL::Chain chain_;
  std::map<std::string, Eigen::VectorXd> reference_configurations_;
};

}  // namespace rrnn
