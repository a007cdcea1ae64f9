"""`rrnn info`: the robot and the default scenario of `rrnn simulate`."""

from __future__ import annotations

from dataclasses import dataclass

import click

import rrnn
from rrnn import report
from rrnn.cli import options as o
from rrnn.cli.build import checked
from rrnn.cli.shell import exit_codes, fail, library, need_stdout, one_line
from rrnn.scenarios import Scenario


@dataclass
class InfoOptions(o.Options):
    urdf: str | None = o.urdf_option()
    tip: str | None = o.tip_option()


@o.command(InfoOptions)
def info(opts: InfoOptions) -> None:
    """Print the robot (joints, limits in rad and rad/s or m and m/s by joint type, tip at its
    home pose in m) and the default scenario of `rrnn simulate`."""
    need_stdout("print the robot")
    if opts.tip is not None and opts.urdf is None:
        fail("--tip needs --urdf")
    s = checked(opts, Scenario, urdf=opts.urdf, tip=opts.tip)
    robot = s.robot
    pos, vel = robot.position_limits, robot.velocity_limits
    click.echo(
        f"robot {robot.name}: {robot.n_joints} joint(s), base {robot.base_link}, "
        f"tip {robot.tip_link}"
    )
    # Units by joint type: a prismatic joint's limits are in m and m/s.
    click.echo(f"{'joint':<16}{'lower':>12}{'upper':>12}{'|vel|':>12}  unit")
    for j, name in enumerate(robot.joint_names):
        click.echo(
            f"{name:<16}{pos[0, j]:>12.4f}{pos[1, j]:>12.4f}{vel[1, j]:>12.4f}  "
            f"{robot.joint_unit(j, 0)}, {robot.joint_unit(j, 1)}"
        )
    q0 = robot.home
    tip_point = robot.forward_kinematics(q0)[:3, 3]
    tip_point[abs(tip_point) < 1e-12] = 0.0  # round-off of the kinematics is not worth printing
    click.echo(f"home q0 (rad): {[round(float(v), 4) for v in q0]}")
    click.echo(f"tip at q0 (m): {[round(float(v), 4) for v in tip_point]}")
    limits = library("", s.limits)
    bounds = ", ".join(
        f"{report.format_bound(limits.lower[k], limits.upper[k])} {rrnn._core.order_unit(k)}"
        for k in range(limits.orders + 1)
    )
    click.echo(
        f"\ndefault scenario (rrnn simulate): path {s.path}, radius {s.size:g} m in the "
        f"plane x = x0 through the start tool point, {s.duration:g} s, timing {s.timing}"
    )
    click.echo(
        f"  N = {s.orders} orders, dt = {s.dt * 1e3:g} ms, bounds of orders "
        f"0..{s.orders} (§5.1): {bounds}"
    )
    try:
        made = rrnn.make_controller(s.robot, s.controller_config()).info
        click.echo(
            "  tuned gains k1..k{} (1/s): {} ({} by check_gains)".format(
                s.orders,
                ", ".join(f"{g:.4g}" for g in made["gains"]),
                "stable" if made["gain_check"]["stable"] else "UNSTABLE",
            )
        )
    except rrnn.RrnnError as exc:
        click.echo(f"  tuned gains: not available for this robot ({one_line(exc)})")


info.help += exit_codes()
