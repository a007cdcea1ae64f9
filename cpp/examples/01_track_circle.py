"""Track the paper's circle with a 5-order RRNN at 1 kHz, driving the stepping API step by step
as a robot controller would (the Python twin of 01_track_circle.cpp)."""

import numpy as np

import rrnn

robot = rrnn.Robot.iiwa14()
q0 = robot.home  # rad, shipped with the URDF
r0 = robot.forward_kinematics(q0)[:3, 3]  # m: the tool point at the start

bounds = list(rrnn.paper.circle_bounds)  # §5.1, rad/s^k for k = 0..5
config = rrnn.Rrnn(
    orders=5,
    dt=1e-3,  # s; gains designed and proven stable at construction
    limits=rrnn.Limits.symmetric(robot.n_joints, bounds),
)
controller = rrnn.make_controller(robot, config)
path = rrnn.Path.circle(r0, 0.15, 30.0, "smooth")  # R = 0.15 m, 30 s

state = controller.initial_state(q0)  # advanced in place by every step
max_error = 0.0  # m
max_abs = np.zeros(len(bounds))  # max |θ^(k)| over joints and time, rad/s^k
for i in range(30000):
    # r_d and its derivatives at t and t + dt: the cascade runs its joint reference one step ahead.
    out = controller.step(path.reference(i * config.dt, config.dt), state)
    max_error = max(max_error, float(np.linalg.norm(out.task_error)))
    for k, d in enumerate(state.derivatives):
        max_abs[k] = max(max_abs[k], float(np.abs(d).max()))

gains = ", ".join(f"{g:.4g}" for g in controller.info["gains"])
print(f"{controller.name}, N = {controller.orders}, gains k1..k5 (1/s): {gains}")
print(f"max tool-point error: {max_error * 1e3:.3f} mm")
for k, b in enumerate(bounds):
    print(f"order {k}: max |θ^(k)|/bound = {max_abs[k] / b:.3f}")
