"""Reading the command line's input files: per-order joint bounds (``--limits``, YAML or JSON) and
waypoints (``--waypoints``, CSV).

Both readers raise `InputFileError` (a ValueError) with one line naming the file and what is wrong.

Limits file
-----------
Bounds of orders k = 0..K, in rad/s^k. Either a mapping ``{"orders": {...}}`` (or the mapping of
orders itself) from order to bound, or a plain list indexed by order::

    orders:
      0: 2.0                                   # ±2 rad, every joint
      1: [0.2, 0.2, 0.2, 0.2, 0.3, 0.3, 0.3]   # ±b per joint (rad/s)
      2: {lower: -0.1, upper: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.2]}
      3: null                                  # unbounded

A bound is a number b >= 0 (the box ±b for every joint), a list of one b per joint, a mapping with
``lower`` and ``upper`` (each a number or one per joint), or null / .inf (unbounded). Orders
missing below the highest one given are unbounded, and so is every order above it: the file
replaces the scenario's bounds as a whole.

Waypoints file
--------------
CSV, one point a row, columns x, y, z (m): offsets from the tool point at the start configuration.
An optional header row (non-numeric cells) is skipped, as are blank lines and lines starting with
``#``. At least two points.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rrnn import _core, files
from rrnn.errors import InputFileError  # noqa: E402  (re-exported: limits_file.InputFileError)
from rrnn.scenarios import MAX_ORDERS

# ---------------------------------------------------------------------------------- limits


def load_limits(
    path, n_joints: int, joint_names: Sequence[str] | None = None, max_order: int = MAX_ORDERS
) -> tuple:
    """Read a limits file; returns bounds by order, ready for `Scenario.bounds`.

    Each entry is a float (symmetric, every joint; inf = unbounded), an array of shape (n,)
    (symmetric per joint) or an array of shape (2, n) (lower row, upper row).
    """
    path = Path(path)
    data = _parse_structured(path)
    return parse_limits(data, n_joints, joint_names, max_order, source=str(path))


def parse_limits(
    data,
    n_joints: int,
    joint_names: Sequence[str] | None = None,
    max_order: int = MAX_ORDERS,
    source: str = "limits",
) -> tuple:
    """The bounds of an already-parsed limits document (see `load_limits`)."""
    names = (
        list(joint_names)
        if joint_names is not None
        else [f"joint {j + 1}" for j in range(n_joints)]
    )

    def fail(msg):
        raise InputFileError(f"{source}: {msg}")

    if isinstance(data, dict) and "orders" in data:
        extra = sorted(str(k) for k in data if k != "orders")
        if extra:
            fail(f"unknown key(s) {', '.join(repr(k) for k in extra)}; expected only 'orders'")
        data = data["orders"]
    if isinstance(data, list):
        entries = dict(enumerate(data))
    elif isinstance(data, dict):
        entries = {}
        for key, value in data.items():
            order = _order_key(key)
            if order is None:
                fail(
                    f"order {key!r} is not an integer 0..{max_order} (expected a mapping "
                    "'orders: {0: ..., 1: ...}' or a list by order)"
                )
            if order in entries:
                fail(f"order {order} is given twice")
            entries[order] = value
    elif data is None:
        fail("the file is empty; give the bounds of each order")
    else:
        fail(
            f"expected a mapping 'orders: {{0: ..., 1: ...}}' or a list by order, got "
            f"{type(data).__name__}"
        )
    if not entries:
        fail("no orders given")
    top = max(entries)
    if min(entries) < 0 or top > max_order:
        bad = min(entries) if min(entries) < 0 else top
        fail(f"order {bad} is outside 0..{max_order}")

    bounds = []
    for k in range(top + 1):
        bounds.append(_bound(entries.get(k), k, n_joints, names, fail))
    return tuple(bounds)


def _order_key(key) -> int | None:
    if isinstance(key, bool):
        return None
    if isinstance(key, int):
        return key
    if isinstance(key, str):
        try:
            return int(key.strip())
        except ValueError:
            return None
    return None


def _bound(value, k: int, n: int, names, fail):
    where = f"order {k}"
    if value is None:
        return math.inf
    if isinstance(value, dict):
        keys = set(value)
        if keys != {"lower", "upper"}:
            missing = sorted({"lower", "upper"} - keys)
            extra = sorted(str(x) for x in keys - {"lower", "upper"})
            what = (
                (f"missing {', '.join(missing)}" if missing else "")
                + ("; " if missing and extra else "")
                + (f"unknown key(s) {', '.join(extra)}" if extra else "")
            )
            fail(
                f"{where}: a lower/upper bound needs exactly the keys 'lower' and 'upper' ({what})"
            )
        lower = _values(value["lower"], f"{where} lower", n, fail, signed=True, none=-math.inf)
        upper = _values(value["upper"], f"{where} upper", n, fail, signed=True, none=math.inf)
        lo = np.broadcast_to(lower, (n,)).astype(float)
        hi = np.broadcast_to(upper, (n,)).astype(float)
        for j in range(n):
            if lo[j] > hi[j]:
                unit = _core.order_unit(k)
                fail(
                    f"{where} ({_core.order_name(k)}), joint {j + 1} ({names[j]}): lower bound "
                    f"{lo[j]:g} {unit} is above the upper bound {hi[j]:g} {unit}"
                )
        return np.stack([lo, hi])
    b = _values(value, where, n, fail, signed=False)
    return float(b) if np.ndim(b) == 0 else b


def _values(value, where: str, n: int, fail, signed: bool, none=math.inf):
    """A number or a list of n numbers; null means `none` (unbounded)."""
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            hint = (
                "; for a [lower, upper] pair write {lower: ..., upper: ...}"
                if len(value) == 2
                else ""
            )
            fail(
                f"{where}: {len(value)} values for {n} joints (give one number for every joint, "
                f"or one per joint){hint}"
            )
        return np.array(
            [_number(v, f"{where}, joint {j + 1}", fail, signed, none) for j, v in enumerate(value)]
        )
    return np.float64(_number(value, where, fail, signed, none))


def _number(value, where: str, fail, signed: bool, none: float) -> float:
    if value is None:
        return none
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        fail(f"{where}: {value!r} is not a number")
    text = value.strip().lower().replace(".inf", "inf") if isinstance(value, str) else value
    if isinstance(value, str) and len(text) > _MAX_NUMBER_CHARS:
        fail(
            f"{where}: {_short(repr(value))} is not a number of at most {_MAX_NUMBER_CHARS} "
            "characters"
        )
    try:
        x = float(text)  # "inf" and YAML's ".inf", if quoted, are accepted
    except ValueError:
        fail(f"{where}: {_short(repr(value))} is not a number")
    except OverflowError:  # an integer above the largest double
        fail(
            f"{where}: {_short(repr(value))} overflows a double (above 1.8e308); write null "
            "or .inf for an unbounded order"
        )
    if math.isinf(x) and isinstance(value, str) and "inf" not in text:
        fail(
            f"{where}: {_short(repr(value))} overflows a double (above 1.8e308); write null "
            "or .inf for an unbounded order"
        )
    if math.isnan(x):
        fail(f"{where}: NaN is not a bound")
    if not signed and x < 0:
        fail(
            f"{where}: a symmetric bound ±b needs b >= 0, got {x:g} (for an asymmetric box "
            "write {lower: ..., upper: ...})"
        )
    return x


def _parse_structured(path: Path):
    text = _read_text(path, "limits file", files.MAX_LIMITS_FILE_BYTES)
    stripped = text.lstrip()
    json_error = None
    if path.suffix.lower() == ".json" or stripped[:1] in ("{", "["):
        try:
            return json.loads(
                text,
                object_pairs_hook=_json_object(path, text),
                parse_float=_json_float(path),
                parse_int=_json_int(path),
            )
        except json.JSONDecodeError as exc:
            json_error = exc
    import yaml

    try:
        return yaml.load(text, Loader=_unique_key_loader(path))
    except yaml.YAMLError as exc:
        if json_error is not None and path.suffix.lower() == ".json":
            raise InputFileError(
                f"{path}: not valid JSON: {json_error.msg} at line "
                f"{json_error.lineno}, column {json_error.colno}"
            ) from None
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise InputFileError(f"{path}: not valid YAML or JSON: {problem}{at}") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        if isinstance(exc, InputFileError):
            raise
        raise InputFileError(f"{path}: not valid YAML or JSON: {_short(str(exc))}") from None


#: Longest text of a value quoted in a message (longer ones are shortened).
_SHOWN_VALUE_CHARS = 60
#: Longest number literal read (characters): more digits than a double holds by far, while an
#: integer of thousands of digits would cost Python a quadratic conversion.
_MAX_NUMBER_CHARS = 400


def _short(text: str) -> str:
    if len(text) <= _SHOWN_VALUE_CHARS:
        return text
    return f"{text[:40]}…{text[-10:]} ({len(text)} characters)"


def _duplicate(path, key, lines) -> InputFileError:
    where = " and ".join(str(n) for n in lines) if lines else "?"
    return InputFileError(
        f"{path}: key {_short(repr(key))} is given twice (lines {where}); "
        "each key may be given once (none is silently replaced)"
    )


def _json_object(path, text: str):
    def hook(pairs):
        seen = set()
        for key, _ in pairs:
            if key in seen:
                # json gives no positions: the lines where the key is written as a key.
                pattern = re.compile(r'"' + re.escape(json.dumps(key)[1:-1]) + r'"\s*:')
                lines = sorted({text.count("\n", 0, m.start()) + 1 for m in pattern.finditer(text)})
                raise _duplicate(path, key, lines)
            seen.add(key)
        return dict(pairs)

    return hook


def _json_float(path):
    def parse(literal: str) -> float:
        if len(literal) > _MAX_NUMBER_CHARS:
            raise InputFileError(
                f"{path}: the number {_short(literal)} has more than {_MAX_NUMBER_CHARS} characters"
            )
        x = float(literal)
        if math.isinf(x):  # 1e999: infinity by overflow, not by intent
            raise InputFileError(
                f"{path}: the number {_short(literal)} overflows a double "
                "(above 1.8e308); write null for an unbounded order"
            )
        return x

    return parse


def _json_int(path):
    def parse(literal: str) -> int:
        if len(literal) > _MAX_NUMBER_CHARS:
            raise InputFileError(
                f"{path}: the number {_short(literal)} has more than {_MAX_NUMBER_CHARS} characters"
            )
        return int(literal)

    return parse


def _unique_key_loader(path):
    """yaml.SafeLoader refusing a key given twice in one mapping, naming it and both lines (the
    safe loader itself keeps the last value)."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            if isinstance(key_node, yaml.ScalarNode) and len(key_node.value) > _MAX_NUMBER_CHARS:
                raise InputFileError(
                    f"{path}: line {key_node.start_mark.line + 1}: the key "
                    f"{_short(key_node.value)} has more than "
                    f"{_MAX_NUMBER_CHARS} characters"
                )
            key = loader.construct_object(key_node, deep=True)
            try:
                line = seen.get(key)
            except TypeError:  # unhashable: the safe loader refuses it itself
                continue
            if line is not None:
                raise _duplicate(path, key, [line, key_node.start_mark.line + 1])
            seen[key] = key_node.start_mark.line + 1
        return loader.construct_mapping(node, deep=deep)

    def scalar_int(loader, node):
        if len(node.value) > _MAX_NUMBER_CHARS:
            raise InputFileError(
                f"{path}: line {node.start_mark.line + 1}: the number "
                f"{_short(node.value)} has more than {_MAX_NUMBER_CHARS} "
                "characters"
            )
        return yaml.SafeLoader.construct_yaml_int(loader, node)

    def scalar_float(loader, node):
        x = yaml.SafeLoader.construct_yaml_float(loader, node)
        if math.isinf(x) and "inf" not in node.value.lower():  # 1e999: by overflow, not intent
            raise InputFileError(
                f"{path}: line {node.start_mark.line + 1}: the number "
                f"{_short(node.value)} overflows a double (above 1.8e308); "
                "write null or .inf for an unbounded order"
            )
        return x

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    Loader.add_constructor("tag:yaml.org,2002:float", scalar_float)
    Loader.add_constructor("tag:yaml.org,2002:int", scalar_int)
    return Loader


def _read_text(path: Path, what: str, max_bytes: int) -> str:
    data = files.read_input(path, what, max_bytes, InputFileError, where=str(path))
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{path}: {what} is not UTF-8 text (byte {exc.start})") from None


# ---------------------------------------------------------------------------------- waypoints


def load_waypoints(path) -> np.ndarray:
    """Read a waypoints CSV; returns an array of shape (m, 3), m >= 2, in m."""
    path = Path(path)
    return parse_waypoints(
        _read_text(path, "waypoints file", files.MAX_WAYPOINTS_FILE_BYTES), source=str(path)
    )


def parse_waypoints(text: str, source: str = "waypoints") -> np.ndarray:
    """The points of waypoints CSV text (see `load_waypoints`)."""
    rows = []
    previous_line = None
    first = True
    for lineno, row in _csv_rows(text, source):
        cells = [c.strip() for c in row]
        numbers = [_maybe_float(c) for c in cells]
        if first and all(x is None for x in numbers):
            first = False  # a header
            if len(cells) != 3:
                raise InputFileError(
                    f"{source}: line {lineno}: the header has {len(cells)} "
                    "columns; expected 3 (x, y, z)"
                )
            continue
        first = False
        if len(cells) != 3:
            raise InputFileError(
                f"{source}: line {lineno}: {len(cells)} columns; expected 3 (x, y, z in m)"
            )
        for c, x in zip(cells, numbers):
            if x is None:
                raise InputFileError(f"{source}: line {lineno}: {c!r} is not a number")
            if not math.isfinite(x):
                raise InputFileError(f"{source}: line {lineno}: {c!r} is not a finite number")
        # Told here by line: the path's own message numbers points from 0, after the start.
        if rows and numbers == rows[-1]:
            raise InputFileError(
                f"{source}: line {lineno} repeats the point of line "
                f"{previous_line} ({', '.join(f'{x:g}' for x in numbers)} m): "
                "a waypoints path cannot have a segment of zero length"
            )
        rows.append(numbers)
        previous_line = lineno
    if len(rows) < 2:
        raise InputFileError(
            f"{source}: {len(rows)} point(s); a waypoints path needs at least 2 "
            "(x, y, z offsets from the start tool point, m)"
        )
    return np.array(rows, dtype=float)


def polyline_length(points: np.ndarray) -> float:
    """Length (m) of the polyline from the start point (the origin) through `points`."""
    pts = np.vstack([np.zeros(3), np.asarray(points, dtype=float)])
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def _csv_rows(text: str, source: str):
    reader = csv.reader(io.StringIO(text))
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:  # a field above csv.field_size_limit(), a NUL byte, ...
            raise InputFileError(
                f"{source}: line {reader.line_num}: not CSV: {exc} (a cell is "
                "one number, x, y or z in m)"
            ) from None
        lineno = reader.line_num
        if not row or all(not c.strip() for c in row):
            continue
        if row[0].lstrip().startswith("#"):
            continue
        yield lineno, row


def _maybe_float(cell: str) -> float | None:
    try:
        return float(cell)
    except ValueError:
        return None
