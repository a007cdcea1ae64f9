"""Every default of a controller or of the simulator is stated once, in C++: the Python layer
reads it from the bound structs and never restates it."""

import ast
import pathlib

import pytest
from click.testing import CliRunner

import rrnn
from rrnn import _core
from rrnn.cli import main

PACKAGE = pathlib.Path(rrnn.__file__).parent
#: The modules that build configs and options; the places where copies of defaults had drifted.
BUILDERS = (
    "scenarios.py",
    "simulate.py",
    *sorted(str(p.relative_to(PACKAGE)) for p in (PACKAGE / "cli").glob("*.py")),
)


def cpp_defaults() -> dict:
    """(struct, field) → default value, for every numeric field of every bound config struct."""
    out = {}
    for cls in list(_core.CONTROLLERS.values()) + [_core.SimulationOptions]:
        obj = cls()
        for f in cls.fields:
            v = getattr(obj, f)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                out[(cls.__name__, f)] = v
    return out


def test_every_controller_registers_a_config_with_fields():
    assert set(_core.CONTROLLERS) >= {"rrnn", "pinv", "rnn"}
    for method, cls in _core.CONTROLLERS.items():
        assert cls.method == method
        assert cls.fields and all(hasattr(cls(), f) for f in cls.fields)


def test_no_builder_module_restates_a_cpp_default():
    # 0, 1 and 2 are too common to mean anything; every other default value is distinctive.
    # Compared with their type: the int 100 of a column width is not the float gain 100.0.
    distinctive = {(type(v), v) for v in cpp_defaults().values() if v not in (0, 1, 2)}
    assert {(float, v) for v in (1.25, 1e-4, 100.0, 0.05, 0.01, 1e-9)} <= distinctive
    found = []
    for name in BUILDERS:
        tree = ast.parse((PACKAGE / name).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Constant)
                and type(node.value) in (int, float)
                and (type(node.value), node.value) in distinctive
            ):
                found.append(f"{name}:{node.lineno}: {node.value!r}")
    assert not found, "literal copies of C++ defaults: " + ", ".join(found)


def test_a_preset_builds_configs_whose_other_fields_are_the_cpp_defaults():
    setup = rrnn.Scenario.preset("circle").build()
    default = rrnn.Rrnn()
    set_by_the_scenario = {"orders", "dt", "limits", "gains", "reference_shares"}
    for f in rrnn.Rrnn.fields:
        if f not in set_by_the_scenario:
            assert repr(getattr(setup.controller, f)) == repr(getattr(default, f)), f
    for method in ("pinv", "rnn"):
        config = rrnn.Scenario.preset("circle", method=method).controller_config()
        for f in type(config).fields:
            if f not in set_by_the_scenario:
                assert repr(getattr(config, f)) == repr(getattr(type(config)(), f)), (method, f)
    assert setup.options.fd_spacing == rrnn.SimulationOptions().fd_spacing
    assert setup.options.tolerance == rrnn.SimulationOptions().tolerance


def test_scenario_defaults_are_read_from_cpp():
    s = rrnn.Scenario()
    assert s.orders == rrnn.Rrnn().orders and s.dt == rrnn.Rrnn().dt
    assert list(s.bounds) == list(rrnn.paper.circle_bounds)


@pytest.mark.parametrize(
    "option,value",
    [
        ("--dt", lambda: rrnn.Rrnn().dt),
        ("--fd-spacing", lambda: rrnn.SimulationOptions().fd_spacing),
        ("--orders", lambda: rrnn.Rrnn().orders),
    ],
)
def test_help_shows_the_cpp_default(option, value):
    text = " ".join(CliRunner().invoke(main, ["simulate", "--help"]).output.split())
    i = text.index(option)
    assert f"{value():g}" in text[i : i + 400], text[i : i + 400]


def test_repr_pastes_back():
    for config in (
        rrnn.Rrnn(orders=3, feedforward=True, gains=[1.0, 2.0, 4.0]),
        rrnn.Pseudoinverse(gain=50.0),
        rrnn.ProjectionRnn(epsilon=2e-4, limits=rrnn.Limits.symmetric(7, [2, 0.2])),
        rrnn.SimulationOptions(fd_spacing=0.02, q0=[0.0] * 7),
    ):
        again = eval(repr(config), {"rrnn": rrnn})
        assert again == config and repr(again) == repr(config)
    limits = rrnn.Limits.symmetric(7, [2.0, 0.2, float("inf")])
    assert eval(repr(limits), {"rrnn": rrnn}) == limits
