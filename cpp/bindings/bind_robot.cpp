#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include <memory>

#include "common.hpp"
#include "rrnn/error.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/robot_model.hpp"

namespace rrnn::py_bind {
namespace {

/// A model with its own workspace: Python holds the GIL, so one workspace per object is enough.
struct PyRobot {
  std::shared_ptr<const RobotModel> model;
  std::unique_ptr<Kinematics> kin;
  explicit PyRobot(RobotModel m)
      : model(std::make_shared<const RobotModel>(std::move(m))),
        kin(std::make_unique<Kinematics>(*model)) {}
};

// Accepts (n,) or (m, n); returns the batch size, or -1 for a single configuration.
py::ssize_t check_q(const PyRobot& r, const Array& q) {
  const py::ssize_t n = r.model->n_joints();
  const bool single = q.ndim() == 1 && q.shape(0) == n;
  const bool batch = q.ndim() == 2 && q.shape(1) == n;
  if (!single && !batch) {
    throw Error("q must have shape (" + std::to_string(n) + ",) or (m, " + std::to_string(n) +
                    "), got " + shape_of(q),
                "q");
  }
  require_finite(q, "q");
  return single ? -1 : q.shape(0);
}

py::array forward(PyRobot& r, const Array& q) {
  const py::ssize_t m = check_q(r, q);
  const int n = r.model->n_joints();
  const py::ssize_t count = m < 0 ? 1 : m;
  Array out = m < 0 ? Array({4, 4}) : Array({count, py::ssize_t(4), py::ssize_t(4)});
  Eigen::Isometry3d pose;
  for (py::ssize_t i = 0; i < count; ++i) {
    r.kin->forward(Eigen::Map<const Eigen::VectorXd>(q.data() + i * n, n), pose);
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(out.mutable_data() + 16 * i) =
        pose.matrix();
  }
  return out;
}

py::array jacobian(PyRobot& r, const Array& q) {
  const py::ssize_t m = check_q(r, q);
  const int n = r.model->n_joints();
  const py::ssize_t count = m < 0 ? 1 : m;
  Array out = m < 0 ? Array({py::ssize_t(6), py::ssize_t(n)})
                    : Array({count, py::ssize_t(6), py::ssize_t(n)});
  Matrix6Xd J(6, n);
  for (py::ssize_t i = 0; i < count; ++i) {
    r.kin->jacobian(Eigen::Map<const Eigen::VectorXd>(q.data() + i * n, n), J);
    Eigen::Map<Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>>(
        out.mutable_data() + 6 * n * i, 6, n) = J;
  }
  return out;
}

py::array link_poses(PyRobot& r, const Array& q) {
  if (check_q(r, q) >= 0) throw Error("link_poses takes one configuration of shape (n,)", "q");
  std::vector<Eigen::Isometry3d> poses;
  r.kin->resize_link_poses(poses);
  r.kin->link_poses(Eigen::Map<const Eigen::VectorXd>(q.data(), q.shape(0)), poses);
  Array out({py::ssize_t(poses.size()), py::ssize_t(4), py::ssize_t(4)});
  for (size_t i = 0; i < poses.size(); ++i) {
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(out.mutable_data() + 16 * i) =
        poses[i].matrix();
  }
  return out;
}

Eigen::MatrixXd two_rows(const Eigen::VectorXd& lo, const Eigen::VectorXd& hi) {
  Eigen::MatrixXd m(2, lo.size());
  m.row(0) = lo.transpose();
  m.row(1) = hi.transpose();
  return m;
}

}  // namespace

std::shared_ptr<const RobotModel> shared_model_of(const py::object& robot) {
  return robot.cast<PyRobot&>().model;
}

void bind_robot(py::module_& m) {
  py::class_<PyRobot>(m, "Robot", "Kinematic chain loaded from a URDF, with its workspace.")
      .def_static(
          "from_urdf",
          [](const std::string& path, const std::string& base, const std::string& tip) {
            return PyRobot(RobotModel::from_urdf_file(path, base, tip));
          },
          py::arg("path"), py::arg("base") = "", py::arg("tip") = "")
      .def_static(
          "from_urdf_string",
          [](const std::string& xml, const std::string& base, const std::string& tip) {
            return PyRobot(RobotModel::from_urdf_string(xml, base, tip));
          },
          py::arg("xml"), py::arg("base") = "", py::arg("tip") = "")
      .def_property_readonly("name", [](const PyRobot& r) { return r.model->name(); })
      .def_property_readonly("n_joints", [](const PyRobot& r) { return r.model->n_joints(); })
      .def_property_readonly("joint_names", [](const PyRobot& r) { return r.model->joint_names(); })
      .def_property_readonly("link_names", [](const PyRobot& r) { return r.model->link_names(); })
      .def_property_readonly("joint_types", [](const PyRobot& r) { return r.model->joint_types(); })
      .def_property_readonly("base_link", [](const PyRobot& r) { return r.model->base_link(); })
      .def_property_readonly("tip_link", [](const PyRobot& r) { return r.model->tip_link(); })
      .def_property_readonly("source", [](const PyRobot& r) { return r.model->source(); })
      .def_property_readonly("urdf", [](const PyRobot& r) { return r.model->urdf(); })
      .def_property_readonly(
          "home", [](const PyRobot& r) { return r.model->home(); },
          "(n,) the model's home configuration (rad)")
      .def_property_readonly(
          "reference_configurations",
          [](const PyRobot& r) { return r.model->reference_configurations(); },
          "named configurations shipped with the model (rad)")
      .def_property_readonly("position_limits",
                             [](const PyRobot& r) {
                               return two_rows(r.model->position_lower(),
                                               r.model->position_upper());
                             })
      .def_property_readonly("velocity_limits",
                             [](const PyRobot& r) {
                               return two_rows(-r.model->velocity_limit(),
                                               r.model->velocity_limit());
                             })
      .def("forward_kinematics", &forward, py::arg("q"))
      .def("jacobian", &jacobian, py::arg("q"))
      .def("link_poses", &link_poses, py::arg("q"))
      .def("__repr__", [](const PyRobot& r) { return r.model->to_string(); });
}

}  // namespace rrnn::py_bind
