"""The ``rrnn`` command line (Click). Wiring only: the work happens in the library modules."""

from __future__ import annotations

import sys

import click
import numpy as np

import rrnn
from rrnn.robot import IIWA14_HOME, Robot


def _fail(message: str) -> None:
    """One clear line on stderr and exit code 2, no traceback."""
    click.echo(f"rrnn: error: {message}", err=True)
    sys.exit(2)


def _load_robot(urdf):
    try:
        return Robot.from_urdf(urdf) if urdf else Robot.iiwa14()
    except (rrnn.RrnnError, ValueError, OSError) as exc:
        _fail(str(exc).removeprefix("rrnn: "))


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(rrnn.__version__, prog_name="rrnn")
def main() -> None:
    """Kinematic control of redundant arms under joint limits of every derivative order."""


@main.command()
@click.option("--urdf", type=click.Path(dir_okay=False), default=None,
              help="URDF file of the robot (default: the bundled KUKA LBR iiwa 14).")
def info(urdf) -> None:
    """Print the robot: joints, limits (rad, rad/s) and the tip pose at the default start θ0."""
    robot = _load_robot(urdf)
    pos = robot.position_limits
    vel = robot.velocity_limits
    click.echo(f"robot {robot.name}: {robot.n_joints} joints, base {robot.base_link}, "
               f"tip {robot.tip_link}")
    click.echo(f"{'joint':<16}{'lower (rad)':>12}{'upper (rad)':>12}{'|vel| (rad/s)':>15}")
    for j, name in enumerate(robot.joint_names):
        click.echo(f"{name:<16}{pos[0, j]:>12.4f}{pos[1, j]:>12.4f}{vel[1, j]:>15.4f}")
    q0 = IIWA14_HOME if robot.n_joints == 7 else np.zeros(robot.n_joints)
    tip = robot.forward_kinematics(q0)
    click.echo(f"θ0 (rad): {np.array2string(q0, precision=3)}")
    click.echo(f"tip at θ0 (m): {np.array2string(tip[:3, 3], precision=4)}")


if __name__ == "__main__":  # pragma: no cover
    main()
