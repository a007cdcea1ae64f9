// IkReference: Taylor-mode derivatives of the closed-loop IK ODE against finite differences of an
// independent long-double run of the same ODE, IK accuracy along the circle and square presets,
// the shares of the bounds the reference itself uses, streaming, null space, validation.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "rrnn/chain_geometry.hpp"
#include "rrnn/error.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/path.hpp"
#include "rrnn/reference.hpp"
#include "rrnn/robot_model.hpp"

namespace {

using rrnn::IkReference;
using rrnn::IkReferenceConfig;
using rrnn::Path;
using rrnn::Result;
using rrnn::Timing;

const rrnn::RobotModel& iiwa() {
  static const rrnn::RobotModel model =
      rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf");
  return model;
}

/// The preset start (rad): flange at about (0.69, 0, 0.51) m.
Eigen::VectorXd theta0() {
  Eigen::VectorXd q(7);
  q << 0, 0.6, 0, -1.2, 0, 0.8, 0;
  return q;
}

Eigen::Vector3d tip_at(const Eigen::VectorXd& q) {
  rrnn::Kinematics kin(iiwa());
  Eigen::Vector3d r;
  kin.tip_position(q, r);
  return r;
}

// The presets as python/rrnn/scenarios.py make_path places them: start at the tool point at
// theta0, in-plane axes u = base y, v = base z.
Path circle_preset(Timing timing = Timing::Smooth) {
  return Path::circle(tip_at(theta0()), 0.15, 30.0, timing, Eigen::Vector3d::UnitY(),
                      Eigen::Vector3d::UnitZ());
}
Path square_preset(Timing timing = Timing::Smooth) {
  return Path::square(tip_at(theta0()), 0.2, 40.0, timing, Eigen::Vector3d::UnitY(),
                      Eigen::Vector3d::UnitZ());
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const rrnn::Error& e) {
    return e.what();
  }
  return "no exception";
}

// ------------------------------------------------------------------------------------------------
// An independent long-double model of the same ODE: direct forward kinematics and Jacobian from
// the ChainGeometry (no series), the smooth circle in closed form, RK4.

using LD = long double;
using Vec3L = Eigen::Matrix<LD, 3, 1>;
using Mat3L = Eigen::Matrix<LD, 3, 3>;
using VecL = Eigen::Matrix<LD, Eigen::Dynamic, 1>;
using Mat3XL = Eigen::Matrix<LD, 3, Eigen::Dynamic>;

constexpr LD kPiL = 3.141592653589793238462643383279502884L;

Mat3L rodrigues(const Vec3L& a, LD q) {
  Mat3L k;
  k << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
  return Mat3L::Identity() + std::sin(q) * k + (1 - std::cos(q)) * k * k;
}

void fk_jacobian(const rrnn::ChainGeometry& g, const VecL& q, Vec3L& p, Mat3XL& jac) {
  const int n = g.n_joints();
  std::vector<Vec3L> z(n), o(n);
  Mat3L rot = Mat3L::Identity();
  Vec3L origin = Vec3L::Zero();
  for (int j = 0; j < n; ++j) {
    const rrnn::ChainGeometry::Joint& joint = g.joints[static_cast<std::size_t>(j)];
    const Mat3L rj = joint.rotation.cast<LD>();
    const Vec3L aj = joint.axis.cast<LD>();
    origin += rot * joint.translation.cast<LD>();
    rot = rot * rj;
    z[j] = rot * aj;
    if (joint.prismatic) {
      origin += z[j] * q(j);
    } else {
      rot = rot * rodrigues(aj, q(j));
    }
    o[j] = origin;
  }
  p = origin + rot * g.tip_translation.cast<LD>();
  jac.resize(3, n);
  for (int j = 0; j < n; ++j) {
    const bool prismatic = g.joints[static_cast<std::size_t>(j)].prismatic;
    jac.col(j) = prismatic ? z[j] : Vec3L(z[j].cross(p - o[j]));
  }
}

/// The smooth circle of circle_preset() in long double: r and r' at t (inside [0, T)).
struct CircleL {
  Vec3L centre, ru, rv;
  LD duration;
  void sample(LD t, Vec3L& r, Vec3L& v) const {
    const LD tau = t / duration, m = 1 - tau, w = tau * m;
    const LD tail = 1 + m * (6 + m * (21 + m * (56 + m * (126 + m * 252))));
    const LD s = tau * tau * tau * tau * tau * tau * tail;
    const LD ds = 2772 * w * w * w * w * w / duration;
    const LD phi = 2 * kPiL * s, dphi = 2 * kPiL * ds;
    r = centre + std::cos(phi) * ru + std::sin(phi) * rv;
    v = dphi * (std::cos(phi) * rv - std::sin(phi) * ru);
  }
};

CircleL circle_l() {
  const Eigen::Vector3d start = tip_at(theta0());
  CircleL c;
  c.ru = Vec3L(0, 0.15L, 0);
  c.rv = Vec3L(0, 0, 0.15L);
  c.centre = start.cast<LD>() - c.ru;
  c.duration = 30;
  return c;
}

struct OdeL {
  const rrnn::ChainGeometry* g;
  CircleL path;
  LD k_r;
  LD k_null;
  VecL q_c;
  VecL rhs(LD t, const VecL& q) const {
    Vec3L p, r, v;
    Mat3XL jac;
    fk_jacobian(*g, q, p, jac);
    path.sample(t, r, v);
    const Mat3L gram = jac * jac.transpose();
    const VecL z = -k_null * (q - q_c);
    const Vec3L y = gram.inverse() * (v + k_r * (r - p) - jac * z);
    return jac.transpose() * y + z;
  }
};

/// theta(t_a + i H), i = 0..count, by RK4 at step H / substeps from theta(t_a) = q_a, one
/// direction only: the discrete solution then deviates from the exact one smoothly in t.
std::vector<VecL> rk4_run(const OdeL& ode, LD t_a, const VecL& q_a, LD big_h, int count,
                          int substeps) {
  std::vector<VecL> out(static_cast<std::size_t>(count + 1));
  out[0] = q_a;
  VecL q = q_a;
  const LD d = big_h / substeps;
  for (int i = 1; i <= count; ++i) {
    for (int s = 0; s < substeps; ++s) {
      const LD t = t_a + big_h * (i - 1) + d * s;
      const VecL k1 = ode.rhs(t, q);
      const VecL k2 = ode.rhs(t + d / 2, q + d / 2 * k1);
      const VecL k3 = ode.rhs(t + d / 2, q + d / 2 * k2);
      const VecL k4 = ode.rhs(t + d, q + d * k3);
      q += d / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
    }
    out[static_cast<std::size_t>(i)] = q;
  }
  return out;
}

/// rk4_run at `substeps` and twice that, Richardson-combined (16 fine - coarse) / 15: the
/// leading h^4 term of RK4's global error cancels, leaving O(h^5).
std::vector<VecL> accurate_run(const OdeL& ode, LD t_a, const VecL& q_a, LD big_h, int count,
                               int substeps) {
  std::vector<VecL> coarse = rk4_run(ode, t_a, q_a, big_h, count, substeps);
  const std::vector<VecL> fine = rk4_run(ode, t_a, q_a, big_h, count, 2 * substeps);
  for (std::size_t i = 0; i < coarse.size(); ++i) coarse[i] = (16 * fine[i] - coarse[i]) / 15;
  return coarse;
}

/// Fornberg's weights: w[k][i] for the k-th derivative at 0 from the points x_i = i - P.
std::vector<std::vector<LD>> fd_weights(int max_order, int p) {
  const int n = 2 * p + 1;
  std::vector<LD> x(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) x[static_cast<std::size_t>(i)] = i - p;
  // c[k][i] after processing all points.
  std::vector<std::vector<LD>> c(static_cast<std::size_t>(max_order + 1),
                                 std::vector<LD>(static_cast<std::size_t>(n), 0));
  LD c1 = 1, c4 = x[0];
  c[0][0] = 1;
  for (int i = 1; i < n; ++i) {
    const int mn = std::min(i, max_order);
    LD c2 = 1;
    const LD c5 = c4;
    c4 = x[static_cast<std::size_t>(i)];
    for (int j = 0; j < i; ++j) {
      const LD c3 = x[static_cast<std::size_t>(i)] - x[static_cast<std::size_t>(j)];
      c2 *= c3;
      if (j == i - 1) {
        for (int k = mn; k >= 1; --k) c[k][i] = c1 * (k * c[k - 1][i - 1] - c5 * c[k][i - 1]) / c2;
        c[0][i] = -c1 * c5 * c[0][i - 1] / c2;
      }
      for (int k = mn; k >= 1; --k) c[k][j] = (c4 * c[k][j] - k * c[k - 1][j]) / c3;
      c[0][j] = c4 * c[0][j] / c3;
    }
    c1 = c2;
  }
  return c;
}

// ------------------------------------------------------------------------------------------------

struct FdCase {
  int orders;
  double null_gain;
  std::vector<int> stops;  // t0 in ms
};

TEST(IkReference, SeriesDerivativesEqualFiniteDifferencesOfALongDoubleRun) {
  // theta_d^(k)(t0) from the series (double) against the k-th derivative, by a 17-point central
  // stencil at spacing H = 0.1 s, of an independent long-double run of the same ODE through the
  // same point, at interior times of the smooth circle. The long-double run starts from the
  // generator's theta_d(t0 - 8 H) and goes forward only (RK4 at H/50 and H/100, Richardson-
  // combined: its deviation from the exact solution is O((H/50)^5) and smooth in t); a fresh
  // generator is then expanded at the run's theta(t0), rounded to double.
  // Error budget, per order k and joint:
  //  - stencil truncation, estimated as the change from the 15-point stencil;
  //  - stencil rounding, eta sum_i |w_ki| / H^k with eta = 1e-17 rad bounding the long-double
  //    run's noise (ulp(1) = 1.1e-19 over ~1e4 RK4 stages);
  //  - the rounding of theta(t0) to double, which the ODE itself amplifies: a state error
  //    delta off the path decays like exp(-K_r t), so its k-th derivative is K_r^k delta. With
  //    delta <= sqrt(n) ulp(|theta|_max) / 2 in joint space and at most cond(J) of it reaching
  //    the task, this floor is K_r^k sqrt(n) ulp(|theta|_max) / 2 cond(J). It is the round-off
  //    of the problem, not of the method: the largest errors are (2..5)e-16 K_r^k rad/s^k at
  //    every order k = 1..8 (a quarter to a half of this floor) and do not change with H
  //    (0.05 vs 0.1 s) or the RK4 step (H/50 vs H/100).
  // Tolerance: 4 x the sum.
  const std::vector<FdCase> cases = {
      {5, 0.0, {7300, 11900, 21200}}, {5, 0.5, {7300, 21200}}, {8, 0.0, {11900}}};
  const rrnn::ChainGeometry geometry = rrnn::ChainGeometry::from_model(iiwa());
  rrnn::Kinematics kin(iiwa());
  const Path path = circle_preset();
  constexpr int kP = 8;
  const LD big_h = 0.1L;
  const int h_ms = 100;
  for (const FdCase& c : cases) {
    IkReferenceConfig config;
    config.orders = c.orders;
    config.null_gain = c.null_gain;
    IkReference ref(iiwa(), config);
    ref.reset(theta0());
    OdeL ode{&geometry, circle_l(), static_cast<LD>(config.task_gain), c.null_gain, VecL::Zero(7)};
    for (int j = 0; j < 7; ++j)
      ode.q_c(j) = 0.5L * (static_cast<LD>(iiwa().position_lower()(j)) +
                           static_cast<LD>(iiwa().position_upper()(j)));
    const auto w17 = fd_weights(c.orders, kP);
    const auto w15 = fd_weights(c.orders, kP - 1);
    std::vector<double> worst(static_cast<std::size_t>(c.orders + 1), 0.0);  // err / tolerance
    int step = 0;
    for (int stop : c.stops) {
      const double t0 = stop * 1e-3;
      SCOPED_TRACE("N = " + std::to_string(c.orders) + ", null_gain " +
                   std::to_string(c.null_gain) + ", t0 = " + std::to_string(t0) + " s");
      const int start = stop - h_ms * kP;
      for (; step <= start; ++step) ASSERT_EQ(ref.advance(path, step * 1e-3), Result::Working);
      const std::vector<VecL> traj =
          accurate_run(ode, static_cast<LD>(start) / 1000,
                       ref.derivatives().row(0).transpose().cast<LD>(), big_h, 2 * kP, 50);
      IkReference at_t0(iiwa(), config);
      const Eigen::VectorXd theta_t0 = traj[kP].cast<double>();
      at_t0.reset(theta_t0);
      ASSERT_EQ(at_t0.advance(path, t0), Result::Working);
      const Eigen::MatrixXd d = at_t0.derivatives();

      rrnn::Matrix3Xd jac(3, 7);
      Eigen::Vector3d tip;
      kin.position_jacobian(theta_t0, tip, jac);
      const Eigen::JacobiSVD<Eigen::Matrix3Xd> svd(jac);
      const double cond = svd.singularValues()(0) / svd.singularValues()(2);
      const double ulp =
          std::nextafter(theta_t0.cwiseAbs().maxCoeff(), 10.0) - theta_t0.cwiseAbs().maxCoeff();
      for (int k = 1; k <= c.orders; ++k) {
        LD wsum = 0;
        for (LD wi : w17[k]) wsum += std::abs(wi);
        const LD hk = std::pow(big_h, static_cast<LD>(k));
        const double fd_rounding = static_cast<double>(1e-17L * wsum / hk);
        const double state_floor = std::pow(config.task_gain, k) * std::sqrt(7.0) * ulp / 2 * cond;
        for (int j = 0; j < 7; ++j) {
          LD fd17 = 0, fd15 = 0;
          for (int i = 0; i < 2 * kP + 1; ++i) fd17 += w17[k][i] * traj[i](j);
          for (int i = 0; i < 2 * kP - 1; ++i) fd15 += w15[k][i] * traj[i + 1](j);
          fd17 /= hk;
          fd15 /= hk;
          const double truncation = static_cast<double>(std::abs(fd17 - fd15));
          const double tolerance = 4 * (truncation + fd_rounding + state_floor);
          const double err = std::abs(d(k, j) - static_cast<double>(fd17));
          EXPECT_LE(err, tolerance) << "order " << k << " joint " << j + 1 << ": series " << d(k, j)
                                    << ", FD " << static_cast<double>(fd17);
          worst[k] = std::max(worst[k], err / tolerance);
          if (std::getenv("RRNN_REF_VERBOSE"))
            std::printf(
                "N %d null %.1f t0 %.1f k %d j %d series %+.6e err %.2e rel %.1e "
                "trunc %.1e fdround %.1e floor %.1e\n",
                c.orders, c.null_gain, t0, k, j + 1, d(k, j), err, err / std::abs(d(k, j)),
                truncation, fd_rounding, state_floor);
        }
      }
    }
    for (int k = 1; k <= c.orders; ++k)
      RecordProperty("N" + std::to_string(c.orders) + "_null" + std::to_string(c.null_gain) +
                         "_order" + std::to_string(k) + "_err_over_tol",
                     std::to_string(worst[k]));
  }
}

// ------------------------------------------------------------------------------------------------
// The presets: IK accuracy and the shares of the bounds the reference uses.

struct PresetRun {
  double max_ik_error = 0;      // m: max over the run of |f(theta_d(t)) - r_d(t)| (Kinematics)
  double max_reported_gap = 0;  // m: | task_error() - that error |
  std::vector<double> peak;     // max over t and joints of |theta_d^(k)|, k = 0..N
  int failures = 0;
};

PresetRun run_preset(const Path& path, int orders) {
  IkReferenceConfig config;
  config.orders = orders;
  IkReference ref(iiwa(), config);
  ref.reset(theta0());
  rrnn::Kinematics kin(iiwa());
  PresetRun run;
  run.peak.assign(static_cast<std::size_t>(orders + 1), 0.0);
  const int steps = static_cast<int>(std::lround(path.duration() / config.dt)) + 1000;
  Eigen::Vector3d r, v, f;
  for (int i = 0; i <= steps; ++i) {
    const double t = i * config.dt;
    if (ref.advance(path, t) != Result::Working) {
      ++run.failures;
      continue;
    }
    const Eigen::VectorXd theta = ref.derivatives().row(0).transpose();
    kin.tip_position(theta, f);
    path.sample(t, r, v);
    const double error = (f - r).norm();
    run.max_ik_error = std::max(run.max_ik_error, error);
    run.max_reported_gap =
        std::max(run.max_reported_gap, std::abs(ref.task_error().norm() - error));
    for (int k = 0; k <= orders; ++k)
      run.peak[static_cast<std::size_t>(k)] = std::max(
          run.peak[static_cast<std::size_t>(k)], ref.derivatives().row(k).cwiseAbs().maxCoeff());
  }
  return run;
}

struct Preset {
  std::string name;
  Path path;
  Eigen::VectorXd bounds;       // b_1..b_5 (rad/s^k), the paper's
  Eigen::VectorXd note_shares;  // s_k to 2 decimals, measured independently by finite differences
};

std::vector<Preset> presets() {
  Eigen::VectorXd circle_b(5), circle_s(5), square_b(5), square_s(5);
  circle_b << 0.2, 0.1, 0.1, 0.2, 0.2;
  circle_s << 0.42, 0.46, 0.27, 0.11, 0.11;
  square_b << 0.1, 0.15, 0.2, 0.4, 0.5;
  square_s << 0.63, 0.20, 0.15, 0.08, 0.08;
  return {{"circle", circle_preset(), circle_b, circle_s},
          {"square", square_preset(), square_b, square_s}};
}

TEST(IkReference, PresetsAreTrackedToANanometreAndUseTheDesignNoteShares) {
  // (b) IK error <= 1e-9 m over the whole run (motion and 1 s of rest after), N = 5, dt = 1 ms,
  // checked with the Kinematics workspace, not the series' own tip.
  // (c) s_k = max_t max_j |theta_d^(k)| / b_k. An independent measurement took them by finite
  // differences of an RK4 reference at H = 10 ms, to 2 decimals (docs/method.md §11 lists them);
  // exact derivatives must agree to that rounding plus the O(H^2) bias of its differences (a
  // relative 1e-3 at most for these smooth paths): 0.006 absolute.
  for (const Preset& preset : presets()) {
    SCOPED_TRACE(preset.name);
    const PresetRun run = run_preset(preset.path, 5);
    EXPECT_EQ(run.failures, 0);
    EXPECT_LE(run.max_ik_error, 1e-9);
    EXPECT_LE(run.max_reported_gap, 1e-12);
    Eigen::VectorXd shares(5);
    for (int k = 1; k <= 5; ++k)
      shares(k - 1) = run.peak[static_cast<std::size_t>(k)] / preset.bounds(k - 1);
    // profile_reference computes the same from the paper's Limits.
    std::vector<double> b = {2.0};
    for (int k = 0; k < 5; ++k) b.push_back(preset.bounds(k));
    const rrnn::ReferenceProfile profile = rrnn::profile_reference(
        iiwa(), preset.path, theta0(), rrnn::Limits::symmetric(7, b), IkReferenceConfig{}, 1.0);
    EXPECT_EQ(profile.shares, shares);
    EXPECT_EQ(profile.steps, static_cast<int>(std::lround(preset.path.duration() / 1e-3)) + 1001);
    EXPECT_LE(profile.max_task_error, 1e-9);
    const rrnn::PoleChoice pole = rrnn::choose_pole(rrnn::Limits::symmetric(7, b), shares, 1e-3);
    std::string text;
    for (int k = 0; k < 5; ++k) text += (k ? " " : "") + std::to_string(shares(k));
    RecordProperty(preset.name + "_shares", text);
    RecordProperty(preset.name + "_max_ik_error_m", std::to_string(run.max_ik_error));
    RecordProperty(preset.name + "_pole", pole.to_string());
    if (std::getenv("RRNN_REF_VERBOSE"))
      std::printf("%s: max IK error %.3g m; shares s_1..s_5 = %s; %s\n", preset.name.c_str(),
                  run.max_ik_error, text.c_str(), pole.to_string().c_str());
    for (int k = 0; k < 5; ++k)
      EXPECT_NEAR(shares(k), preset.note_shares(k), 0.006) << "order " << k + 1;
    EXPECT_TRUE(pole.reference_within_bounds());
  }
}

TEST(IkReference, StreamingEqualsThePathVariantBitForBit) {
  IkReferenceConfig config;
  config.orders = 4;
  IkReference by_path(iiwa(), config), by_stream(iiwa(), config);
  by_path.reset(theta0());
  by_stream.reset(theta0());
  const Path path = circle_preset();
  Eigen::Matrix3Xd now(3, config.orders + 2), next(3, config.orders + 2);
  // The stream hands back its previous r_next as r_now, so both reuse the expansion at t.
  path.sample_derivatives(0.0, config.orders + 1, next);
  for (int i = 0; i < 2000; ++i) {
    const double t = i * 1e-3;
    now = next;
    path.sample_derivatives(t + 1e-3, config.orders + 1, next);
    ASSERT_EQ(by_path.advance(path, t), Result::Working);
    ASSERT_EQ(by_stream.advance(now, next), Result::Working);
    ASSERT_EQ(by_path.derivatives(), by_stream.derivatives()) << "t = " << t;
    ASSERT_EQ(by_path.step_mean_top(), by_stream.step_mean_top()) << "t = " << t;
    ASSERT_EQ(by_path.theta(), by_stream.theta()) << "t = " << t;
  }
}

TEST(IkReference, StepMeanIsTheMeanOfTheTopOrderOverTheStep) {
  // u_d = (theta^(N-1)(t + h) - theta^(N-1)(t)) / h; with theta^(N-1) smooth this is
  // theta^(N)(t) + h/2 theta^(N+1)(t) + O(h^2): the lookahead's top row and the mean agree with
  // the two-term expansion to O(h^2) relative, and differ from theta^(N)(t) alone by ~h/2.
  IkReferenceConfig config;
  config.orders = 3;
  IkReference ref(iiwa(), config);
  ref.reset(theta0());
  const Path path = circle_preset();
  for (int i = 0; i <= 9000; ++i) ASSERT_EQ(ref.advance(path, i * 1e-3), Result::Working);
  const int n = config.orders;
  const Eigen::VectorXd top = ref.derivatives().row(n).transpose();
  const Eigen::VectorXd next_top = ref.lookahead().row(n).transpose();
  const Eigen::VectorXd expected =
      (ref.lookahead().row(n - 1) - ref.derivatives().row(n - 1)).transpose() / 1e-3;
  EXPECT_EQ(ref.step_mean_top(), expected);
  // Trapezoid of theta^(N) over the step is exact to O(h^3 theta^(N+2)) per step.
  const Eigen::VectorXd trapezoid = 0.5 * (top + next_top);
  EXPECT_LE((ref.step_mean_top() - trapezoid).cwiseAbs().maxCoeff(),
            1e-6 * top.cwiseAbs().maxCoeff());
  EXPECT_GT((ref.step_mean_top() - top).cwiseAbs().maxCoeff(),
            100 * (ref.step_mean_top() - trapezoid).cwiseAbs().maxCoeff());
}

TEST(IkReference, NullSpaceTermCentresTheJointsWithoutMovingTheTip) {
  // At rest (before the path starts) the pull moves theta_d along the self-motion manifold:
  // |theta_d - q_c| (q_c = 0, the middle of the iiwa's limits) falls monotonically and the tip
  // stays put; without the pull theta_d does not move. On the moving circle it still tracks.
  const Path path = circle_preset();
  for (double null_gain : {0.0, 1.0}) {
    SCOPED_TRACE("null_gain " + std::to_string(null_gain));
    IkReferenceConfig config;
    config.null_gain = null_gain;
    IkReference ref(iiwa(), config);
    ref.reset(theta0());
    double previous = theta0().norm();
    for (int i = 0; i < 10000; ++i) {
      ASSERT_EQ(ref.advance(path, -20.0 + i * 1e-3), Result::Working);
      const double distance = ref.theta().norm();
      if (null_gain > 0) {
        ASSERT_LE(distance, previous) << "step " << i;
      }
      previous = distance;
      ASSERT_LE(ref.task_error().norm(), 1e-12) << "step " << i;
    }
    if (null_gain > 0) {
      EXPECT_LT(ref.theta().norm(), 0.98 * theta0().norm());
    } else {
      EXPECT_LE((ref.theta() - theta0()).cwiseAbs().maxCoeff(), 1e-15);
    }
    rrnn::Kinematics kin(iiwa());
    Eigen::Vector3d r, v, f;
    double worst = 0;
    ref.reset(theta0());
    for (int i = 0; i <= 30000; ++i) {
      const double t = i * 1e-3;
      ASSERT_EQ(ref.advance(path, t), Result::Working);
      kin.tip_position(ref.derivatives().row(0).transpose(), f);
      path.sample(t, r, v);
      worst = std::max(worst, (f - r).norm());
    }
    EXPECT_LE(worst, 1e-9);
  }
}

TEST(IkReference, DampingTradesAccuracyForRobustness) {
  // mu = 1e-3 m: J+ shrinks every task direction by sigma^2 / (sigma^2 + mu^2), so the loop
  // leaves a velocity-proportional error; it must be visible (> 1e-9 m) yet small (< 1e-5 m).
  IkReferenceConfig config;
  config.damping = 1e-3;
  IkReference ref(iiwa(), config);
  ref.reset(theta0());
  const Path path = circle_preset();
  double worst = 0;
  for (int i = 0; i <= 30000; ++i) {
    ASSERT_EQ(ref.advance(path, i * 1e-3), Result::Working);
    worst = std::max(worst, ref.task_error().norm());
  }
  EXPECT_GT(worst, 1e-9);
  EXPECT_LT(worst, 1e-5);
}

TEST(IkReference, BadInputIsRefusedAndLeavesTheStateAlone) {
  IkReference ref(iiwa());
  ref.reset(theta0());
  const Path path = circle_preset();
  ASSERT_EQ(ref.advance(path, 0.0), Result::Working);
  const Eigen::VectorXd theta = ref.theta();
  const Eigen::MatrixXd d = ref.derivatives();
  EXPECT_EQ(ref.advance(path, std::nan("")), Result::ErrorInvalidInput);
  EXPECT_EQ(ref.advance(path, std::numeric_limits<double>::infinity()), Result::ErrorInvalidInput);
  Eigen::Matrix3Xd short_r = Eigen::Matrix3Xd::Zero(3, 6);  // N + 2 = 7 needed
  Eigen::Matrix3Xd ok = Eigen::Matrix3Xd::Zero(3, 7);
  EXPECT_EQ(ref.advance(short_r, ok), Result::ErrorInvalidInput);
  EXPECT_EQ(ref.advance(ok, short_r), Result::ErrorInvalidInput);
  Eigen::Matrix3Xd nan_r = ok;
  nan_r(1, 3) = std::nan("");
  EXPECT_EQ(ref.advance(ok, nan_r), Result::ErrorInvalidInput);
  EXPECT_EQ(ref.theta(), theta);
  EXPECT_EQ(ref.derivatives(), d);
  // After the refusals the run continues where it was.
  EXPECT_EQ(ref.advance(path, 1e-3), Result::Working);
}

TEST(IkReference, SingularJacobianWithoutDampingIsReported) {
  // Straight up (theta = 0) the iiwa's position Jacobian has rank 2: J J^T is singular.
  IkReference ref(iiwa());
  ref.reset(Eigen::VectorXd::Zero(7));
  const Path path = Path::line(tip_at(Eigen::VectorXd::Zero(7)),
                               tip_at(Eigen::VectorXd::Zero(7)) + Eigen::Vector3d(0, 0.01, 0), 1.0,
                               Timing::Smooth);
  EXPECT_EQ(ref.advance(path, 0.0), Result::ErrorNonFinite);
  EXPECT_EQ(ref.theta(), Eigen::VectorXd::Zero(7));
  IkReferenceConfig damped;
  damped.damping = 1e-3;
  IkReference robust(iiwa(), damped);
  robust.reset(Eigen::VectorXd::Zero(7));
  EXPECT_EQ(robust.advance(path, 0.0), Result::Working);
}

TEST(IkReference, AChainOfTwoJointsIsRefusedUpFrontWithoutDamping) {
  // A planar 2R arm: J J^T is 3x3 of rank 2 everywhere, so the exact reference cannot exist.
  const rrnn::RobotModel planar =
      rrnn::RobotModel::from_urdf_file(RRNN_FIXTURE_DIR "/planar2.urdf");
  const std::string message = error_of([&] { IkReference r(planar); });
  EXPECT_NE(message.find("has 2 moving joint(s)"), std::string::npos) << message;
  EXPECT_NE(message.find("at least 3 joints"), std::string::npos) << message;
  // Damped, the reference is a least-squares one and is built (and runs).
  IkReferenceConfig damped;
  damped.damping = 1e-3;
  IkReference ref(planar, damped);
  Eigen::VectorXd q0(2);
  q0 << 0.3, 1.2;
  ref.reset(q0);
  rrnn::Kinematics kin(planar);
  Eigen::Vector3d p0;
  kin.tip_position(q0, p0);
  const Path path = Path::line(p0, p0 + Eigen::Vector3d(0, 0.01, 0), 1.0, Timing::Smooth);
  EXPECT_EQ(ref.advance(path, 0.0), Result::Working);
}

TEST(IkReference, ValidatesConfigAndStart) {
  const auto make = [](IkReferenceConfig c) { return [c] { IkReference r(iiwa(), c); }; };
  IkReferenceConfig c;
  c.orders = 0;
  EXPECT_NE(error_of(make(c)).find("orders 0 is outside the supported range 1..8"),
            std::string::npos);
  c.orders = 9;
  EXPECT_NE(error_of(make(c)).find("orders 9"), std::string::npos);
  c = {};
  c.dt = 0;
  EXPECT_NE(error_of(make(c)).find("dt is 0 s, must be finite and > 0"), std::string::npos);
  c = {};
  c.task_gain = -1;
  EXPECT_NE(error_of(make(c)).find("task_gain K_r is -1 1/s"), std::string::npos);
  c = {};
  c.damping = std::nan("");
  EXPECT_NE(error_of(make(c)).find("damping mu is nan m"), std::string::npos);
  c = {};
  c.null_gain = -0.5;
  EXPECT_NE(error_of(make(c)).find("null_gain k_null is -0.5 1/s"), std::string::npos);
  c = {};
  c.null_target = Eigen::VectorXd::Zero(6);
  EXPECT_NE(error_of(make(c)).find("null_target has 6 entries, the model has 7 joints"),
            std::string::npos);
  c.null_target = Eigen::VectorXd::Zero(7);
  c.null_target(2) = std::numeric_limits<double>::infinity();
  EXPECT_NE(error_of(make(c)).find("null_target of joint 3 (iiwa_joint_3) is inf"),
            std::string::npos);
  IkReference ref(iiwa());
  EXPECT_NE(error_of([&] {
              ref.reset(Eigen::VectorXd::Zero(3));
            }).find("theta0 has 3 entries, the model has 7 joints"),
            std::string::npos);
  Eigen::VectorXd bad = theta0();
  bad(4) = std::nan("");
  EXPECT_NE(error_of([&] { ref.reset(bad); }).find("theta0 of joint 5 is nan"), std::string::npos);
  EXPECT_EQ(IkReferenceConfig{}.to_string(),
            "IkReferenceConfig(orders=5, dt=0.001 s, task_gain=10 1/s, damping=0 m, null_gain=0 "
            "1/s)");
}

}  // namespace
