#pragma once
#include <Eigen/Core>
#include <string>
#include <vector>

// rrnn and the Orocos KDL it links agree on 16-byte Eigen alignment (cmake/rrnnDependencies.cmake);
// a translation unit with another value disagrees with the library on how Eigen heap blocks are
// aligned and freed, which crashes far from the cause.
#if EIGEN_MAX_ALIGN_BYTES != 16
#error "rrnn: compile with -DEIGEN_MAX_ALIGN_BYTES=16 (the CMake target rrnn::rrnn sets it)"
#endif

namespace KDL {
class Chain;
}

namespace rrnn {

class RobotModel;

/// The kinematic chain of a `RobotModel` compiled once into plain Eigen data: everything forward
/// kinematics needs, with fixed joints folded away. KDL is read only while compiling; nothing here
/// refers to it afterwards, so evaluating the chain never calls KDL.
///
/// Convention (all frames right-handed, rotations act on column vectors, lengths in m):
///
///   F_{-1}(q) = I (the base link's frame),
///   F_j(q)    = F_{j-1}(q) · [R_j, p_j] · M_j(q_j),          j = 0 … n−1 (moving joints only),
///   T_tip(q)  = F_{n−1}(q) · [R_tip, p_tip],
///
/// where [R, p] is the rigid transform x ↦ R x + p, and the joint motion is
///
///   M_j(q_j) = [Rot(a_j, q_j), 0]   revolute: rotation by q_j (rad) about the unit axis a_j,
///                                    right-handed (Rodrigues: I + sin q [a]× + (1 − cos q) [a]×²),
///   M_j(q_j) = [I, q_j · a_j]       prismatic: translation by q_j (m) along a_j.
///
/// So F_j is joint j's frame *after* its motion, [R_j, p_j] is the pose of joint j's frame at
/// q_j = 0 relative to F_{j−1} (every fixed joint in between multiplied in), a_j is expressed in
/// joint j's own frame (it is the same before and after the motion), and [R_tip, p_tip] is the
/// pose of the tip link relative to the last moving joint's frame. Joint j's frame origin lies on
/// its rotation axis; for a URDF chain joint j's frame is exactly the frame of its child link.
///
/// Consequences used by the kinematics: the tip position is p(q) = T_tip(q) · 0, the world axis of
/// joint j is z_j = rot(F_j) a_j, its origin o_j = trans(F_j), and the position Jacobian column is
/// z_j × (p − o_j) (revolute) or z_j (prismatic).
///
/// The layout of this struct is a stable interface (other algorithms, e.g. power-series forward
/// kinematics, are built on it): fields are only ever added, never changed in meaning.
struct ChainGeometry {
  struct Joint {
    Eigen::Matrix3d rotation;     ///< R_j: joint j's frame at q_j = 0 in F_{j−1}
    Eigen::Vector3d translation;  ///< p_j (m): its origin in F_{j−1}
    Eigen::Vector3d axis;         ///< a_j: unit axis in joint j's frame
    bool prismatic = false;       ///< q_j in m along a_j if true, else rad about a_j
  };
  /// A link frame (fixed joints included), for drawing and logging every body: pose
  /// F_joint(q) · [rotation, translation], with joint = −1 meaning the base frame F_{−1} = I.
  struct Link {
    int joint = -1;               ///< index of the last moving joint at or before this link
    Eigen::Matrix3d rotation;     ///< relative to F_joint
    Eigen::Vector3d translation;  ///< (m) relative to F_joint
  };

  std::vector<Joint> joints;  ///< the moving joints, base to tip (size n)
  Eigen::Matrix3d tip_rotation = Eigen::Matrix3d::Identity();  ///< R_tip, in F_{n−1}
  Eigen::Vector3d tip_translation = Eigen::Vector3d::Zero();   ///< p_tip (m), in F_{n−1}
  /// Every link in `RobotModel::link_names()` order: the base (identity) and then the child link
  /// of each chain segment; the last one is the tip, equal to T_tip.
  std::vector<Link> links;

  int n_joints() const { return static_cast<int>(joints.size()); }

  /// Compiles `model.chain()`.
  static ChainGeometry from_model(const RobotModel& model);
  /// Compiles a KDL chain of revolute (RotAxis/RotX/RotY/RotZ), prismatic (TransAxis/TransX/…)
  /// and fixed joints. Throws rrnn::Error naming the joint if one is not of that form (e.g. a KDL
  /// joint with a scale other than 1), checked by comparing with KDL at a probe angle.
  static ChainGeometry from_chain(const KDL::Chain& chain);
};

/// A rotation whose third column is the unit vector a (a joint axis): the frame in which that
/// joint turns about z. Exactly I for a = e_z (the common URDF case adds no round-off), exact
/// permutations for ±e_x, e_y, −e_z. The kinematics kernel and the joint reference's series both
/// work in these frames.
Eigen::Matrix3d axis_to_z_frame(const Eigen::Vector3d& a);

}  // namespace rrnn
