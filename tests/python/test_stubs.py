"""python/rrnn/_core.pyi describes the compiled module as it is: every public name of rrnn._core
(classes, functions, submodules) is declared in the stub and every name the stub declares exists;
a struct class (one with a `fields` tuple) declares exactly its fields as attributes; every other
class declares every public attribute; and functions and methods take the parameters the
bindings take. A field added in C++ and not in the stub fails here."""

from __future__ import annotations

import ast
import inspect
import types
from pathlib import Path

import pytest

import rrnn
from rrnn import _core

STUB = Path(rrnn.__file__).with_name("_core.pyi")


def _public(name: str) -> bool:
    return not name.startswith("_")


# ------------------------------------------------------------------------------- the stub


def _annotation_is_classvar(node: ast.AnnAssign) -> bool:
    ann = node.annotation
    target = ann.value if isinstance(ann, ast.Subscript) else ann
    return (isinstance(target, ast.Name) and target.id == "ClassVar") or (
        isinstance(target, ast.Attribute) and target.attr == "ClassVar"
    )


def _assigned_names(node: ast.stmt) -> list:
    if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
        return [node.target.id]
    if isinstance(node, ast.Assign):
        return [t.id for t in node.targets if isinstance(t, ast.Name)]
    return []


class StubClass:
    """What one class of the stub declares."""

    def __init__(self, node: ast.ClassDef):
        self.node = node
        self.members: set = set()  # every declared name: methods, properties, attributes
        self.attributes: list = []  # annotated instance attributes (not ClassVar): the fields
        self.functions: dict = {}  # name -> [FunctionDef, ...] (several for @overload)
        for item in node.body:
            if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                self.members.add(item.name)
                self.functions.setdefault(item.name, []).append(item)
            elif isinstance(item, ast.ClassDef):
                self.members.add(item.name)
            else:
                names = _assigned_names(item)
                self.members.update(names)
                if isinstance(item, ast.AnnAssign) and not _annotation_is_classvar(item):
                    self.attributes += names


def _parse_stub():
    tree = ast.parse(STUB.read_text(encoding="utf-8"), filename=str(STUB))
    classes, functions, names = {}, {}, set()
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            classes[node.name] = StubClass(node)
            names.add(node.name)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            functions.setdefault(node.name, []).append(node)
            names.add(node.name)
        else:
            names.update(_assigned_names(node))
    return classes, functions, names


STUB_CLASSES, STUB_FUNCTIONS, STUB_NAMES = _parse_stub()


# ----------------------------------------------------------------------------- the module


def _module_names() -> set:
    return {n for n in dir(_core) if _public(n)}


def _module_classes() -> list:
    return sorted(n for n in _module_names() if isinstance(getattr(_core, n), type))


def _own_public_attributes(cls: type) -> set:
    """Public attributes of `cls`, without what it inherits from bases outside rrnn._core
    (object, pybind11's base object, ValueError, …)."""
    inherited = set()
    for base in cls.__mro__[1:]:
        if base.__module__ != _core.__name__:
            inherited.update(dir(base))
    return {n for n in dir(cls) if _public(n) and n not in inherited}


def _struct_fields(cls: type):
    fields = cls.__dict__.get("fields")
    return tuple(fields) if isinstance(fields, tuple) else None


def _split_top_level(text: str) -> list:
    """Split a parameter list at the commas outside brackets and quotes."""
    parts, depth, quote, start = [], 0, None, 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts if p.strip()]


def _normalise(name: str) -> str:
    return "**" if name.startswith("**") else "*" if name.startswith("*") else name


def _binding_parameters(obj, name: str):
    """Parameter names from pybind11's signature line `name(a: T, b: U = 1) -> R`; None when the
    object is overloaded or has no such line."""
    doc = inspect.getdoc(obj) or ""
    first = doc.splitlines()[0] if doc else ""
    if not first.startswith(name + "(") or "Overloaded function" in doc:
        return None
    depth = 0
    for i, ch in enumerate(first[len(name) :], start=len(name)):
        depth += ch == "("
        depth -= ch == ")"
        if depth == 0:
            inner = first[len(name) + 1 : i]
            break
    else:
        return None
    return [_normalise(p.split(":")[0].split("=")[0].strip()) for p in _split_top_level(inner)]


def _stub_parameters(fn: ast.FunctionDef) -> list:
    a = fn.args
    names = [p.arg for p in a.posonlyargs + a.args]
    if a.vararg:
        names.append("*")
    names += [p.arg for p in a.kwonlyargs]
    if a.kwarg:
        names.append("**")
    return names


# ---------------------------------------------------------------------------------- tests


def test_stub_parses_and_is_the_packaged_file():
    assert STUB.is_file(), STUB
    assert STUB_CLASSES and STUB_FUNCTIONS


def test_every_public_name_of_the_module_is_in_the_stub():
    missing = sorted(_module_names() - STUB_NAMES)
    assert not missing, f"rrnn._core has {missing}, which _core.pyi does not declare"


def test_every_public_name_of_the_stub_is_in_the_module():
    stub_public = {n for n in STUB_NAMES if _public(n)}
    stale = sorted(stub_public - _module_names())
    assert not stale, f"_core.pyi declares {stale}, which rrnn._core does not have"


def test_kinds_agree():
    """A class is a class in both, a function a function, a submodule a class or a variable."""
    for name in sorted(_module_names() & STUB_NAMES):
        obj = getattr(_core, name)
        if isinstance(obj, type):
            assert name in STUB_CLASSES, f"{name} is a class in rrnn._core"
        elif isinstance(obj, types.ModuleType):
            assert name in STUB_CLASSES, f"submodule {name}: declare it as a class of attributes"
        elif callable(obj):
            assert name in STUB_FUNCTIONS, f"{name} is a function in rrnn._core"
        else:
            assert name not in STUB_CLASSES and name not in STUB_FUNCTIONS, (
                f"{name} is a value in rrnn._core"
            )


@pytest.mark.parametrize("name", _module_classes())
def test_class_members(name):
    cls = getattr(_core, name)
    stub = STUB_CLASSES[name]
    fields = _struct_fields(cls)
    if fields is not None:
        declared = stub.attributes
        assert sorted(declared) == sorted(fields), (
            f"{name}.fields = {fields}; _core.pyi declares the attributes {declared} "
            f"(missing {sorted(set(fields) - set(declared))}, "
            f"extra {sorted(set(declared) - set(fields))})"
        )
        assert len(declared) == len(set(declared)), f"{name}: a field is declared twice"
    actual = _own_public_attributes(cls)
    missing = sorted(actual - stub.members)
    assert not missing, f"rrnn._core.{name} has {missing}, which _core.pyi does not declare"
    stale = sorted(n for n in stub.members if _public(n) and not hasattr(cls, n))
    assert not stale, f"_core.pyi declares {name}.{stale}, which rrnn._core.{name} lacks"


@pytest.mark.parametrize(
    "name", sorted(n for n in _module_names() if isinstance(getattr(_core, n), types.ModuleType))
)
def test_submodule_members(name):
    module = getattr(_core, name)
    actual = {n for n in dir(module) if _public(n)}
    declared = {n for n in STUB_CLASSES[name].members if _public(n)}
    assert declared == actual, (
        f"rrnn._core.{name}: missing in the stub "
        f"{sorted(actual - declared)}, stale {sorted(declared - actual)}"
    )


def _callables():
    """(qualified name, runtime object, stub FunctionDefs) of every function and method."""
    out = []
    for name in sorted(_module_names()):
        obj = getattr(_core, name)
        if name in STUB_FUNCTIONS and callable(obj) and not isinstance(obj, type):
            out.append((name, obj, STUB_FUNCTIONS[name]))
        if isinstance(obj, type) and name in STUB_CLASSES:
            for member, defs in STUB_CLASSES[name].functions.items():
                if member.startswith("__") or not hasattr(obj, member):
                    continue
                raw = inspect.getattr_static(obj, member)
                if isinstance(raw, property):
                    continue
                out.append((f"{name}.{member}", getattr(obj, member), defs))
    return out


CALLABLES = _callables()


@pytest.mark.parametrize("qualname, obj, defs", CALLABLES, ids=[c[0] for c in CALLABLES])
def test_parameters_match_the_bindings(qualname, obj, defs):
    expected = _binding_parameters(obj, qualname.rsplit(".", 1)[-1])
    if expected is None or len(defs) != 1:
        pytest.skip("overloaded or no pybind11 signature")
    declared = _stub_parameters(defs[0])
    if expected[:1] == ["self"]:  # a method: the receiver is `self` in both
        assert declared[:1] == ["self"], f"{qualname}: the stub's method has no self"
        expected, declared = expected[1:], declared[1:]
    # A binding's **kwargs may carry any name in the stub (`**changes`).
    assert declared == expected, f"{qualname}: the binding takes {expected}, the stub {declared}"


def test_a_missing_field_is_caught():
    """The check itself: the stub with one line of a struct's field deleted (as if the field had
    been added in C++ and not here) fails the field comparison."""
    lines = STUB.read_text(encoding="utf-8").splitlines(keepends=True)
    for name in ("Rrnn", "SimulationOptions", "StepOutput"):
        stub = STUB_CLASSES[name]
        field = next(
            n
            for n in stub.node.body
            if isinstance(n, ast.AnnAssign) and not _annotation_is_classvar(n)
        )
        broken = ast.parse("".join(lines[: field.lineno - 1] + lines[field.lineno :]))
        node = next(n for n in broken.body if isinstance(n, ast.ClassDef) and n.name == name)
        declared = StubClass(node).attributes
        assert sorted(declared) != sorted(getattr(_core, name).fields), name
        assert set(getattr(_core, name).fields) - set(declared) == {field.target.id}
