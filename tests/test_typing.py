"""The type check covers the whole project and the packages ship their types (PEP 561).

`.ci/run` runs mypy with pyproject.toml [tool.mypy]; this test keeps that table from shrinking
back to part of the tree, and every package's `py.typed` marker in place and packaged.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PACKAGES = PYPROJECT["tool"]["importlinter"]["root_packages"]


def test_mypy_checks_every_package_whole():
    mypy = PYPROJECT["tool"]["mypy"]
    assert sorted(mypy["files"]) == sorted(PACKAGES)
    assert mypy.get("follow_imports", "normal") == "normal"  # "silent"/"skip" would hide errors
    assert mypy.get("check_untyped_defs") is True


def test_every_package_ships_py_typed():
    data = PYPROJECT["tool"]["setuptools"]["package-data"]
    for pkg in PACKAGES:
        assert (ROOT / pkg / "py.typed").is_file(), f"{pkg}/py.typed missing"
        assert "py.typed" in data.get(pkg, []), f"[tool.setuptools.package-data] {pkg} lacks py.typed"


def test_protocols_and_their_classes_have_different_names():
    """A `typing.Protocol` of drivers.interfaces never shares its name with a class of the project
    (the CAN drivers' `Actuator`, `Rig`, ... are implementations of `ActuatorApi`, `RigApi`, ...)."""
    import re
    from typing import Protocol

    import drivers.interfaces as ifc

    protocols = {n for n, v in vars(ifc).items() if isinstance(v, type) and v.__module__ == ifc.__name__
                 and Protocol in v.__mro__}
    assert {"RigApi", "ActuatorApi", "ForceSensorApi", "TipImuApi", "CameraApi"} <= protocols
    defines = re.compile(rf"^\s*class ({'|'.join(sorted(protocols))})\b", re.M)
    classes = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            if path == ROOT / "drivers" / "interfaces.py":
                continue
            for m in defines.finditer(path.read_text(encoding="utf-8")):
                classes[m.group(1)] = path.relative_to(ROOT)
    assert not classes, f"classes named like a protocol of drivers/interfaces.py: {classes}"
