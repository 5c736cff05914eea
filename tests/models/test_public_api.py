"""Every public function of models/ refuses non-finite input with a ValueError.

Found generically — every module of the package, every function it exports (``__all__``, else its
public functions defined there) — so a new model function is covered the day it is added: each is
wrapped by `models.inputs.checked`, and NaN (and ±inf, unless the function documents it as a value,
e.g. a rigid spring) in any of its numeric arguments is a ValueError naming the function and the
argument, before anything is computed (never NaN out, never another exception).
"""

from __future__ import annotations

import importlib
import inspect
import math
import pkgutil

import numpy as np
import pytest

import models

#: the schema converter, the parameter-file loader and the contract itself take tables, not numbers
NOT_MODEL_FUNCTIONS = ("models.schema", "models.params", "models.inputs", "models.errors")


def _public_functions() -> list:
    seen, out = set(), []
    for info in pkgutil.walk_packages(models.__path__, "models."):
        mod = importlib.import_module(info.name)
        if mod.__name__.startswith(NOT_MODEL_FUNCTIONS):
            continue
        names = getattr(mod, "__all__", None)
        if names is None:
            names = [n for n, v in vars(mod).items() if inspect.isfunction(v) and not n.startswith("_")
                     and v.__module__ == mod.__name__]
        for n in names:
            f = getattr(mod, n)
            if not inspect.isfunction(f) or f.__module__.startswith(NOT_MODEL_FUNCTIONS):
                continue
            key = (f.__module__, f.__qualname__)
            if key not in seen:
                seen.add(key)
                out.append(f)
    return out


FUNCTIONS = _public_functions()


def _bundled(annotation: str):
    """A valid instance for a parameter-set argument, by its annotation's class name."""
    from models.arm import load_arm_params
    from models.gccr import load_gccr_params
    from models.gccr_bending import bent_tip
    from models.notched import load_notched_params

    arm = load_arm_params()
    table = {"GccrParams": load_gccr_params, "NotchedParams": load_notched_params,
             "BentTip": lambda: bent_tip(0.5, 0.2),
             "ArmParams": lambda: arm, "CylinderParams": lambda: arm.small_cylinder,
             "FrictionRigParams": lambda: load_notched_params().friction_rig}
    for name, make in table.items():
        if name in annotation:
            return make()
    return None


def _numeric(p: inspect.Parameter) -> bool:
    ann = str(p.annotation) if p.annotation is not p.empty else ""
    if p.name in ("params", "cyl", "rig", "source") or p.kind in (p.VAR_KEYWORD,):
        return False
    if any(t in ann for t in ("str", "bool", "Params", "Sequence[str]", "Callable")) or "int" in ann \
            and "float" not in ann:
        return False
    d = p.default
    return d is p.empty or (isinstance(d, int | float) and not isinstance(d, bool)) or (
        d is None and "float" in ann)


def _good_args(sig: inspect.Signature) -> dict:
    """Values the input checks accept for every required argument (defaults for the others)."""
    out = {}
    for p in sig.parameters.values():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) or p.default is not p.empty:
            continue
        ann = str(p.annotation) if p.annotation is not p.empty else ""
        inst = _bundled(ann) if p.name in ("params", "cyl", "rig") or ann[:1].isupper() else None
        out[p.name] = inst if inst is not None else 0.5
    return out


def _cases():
    for f in FUNCTIONS:
        sig = inspect.signature(f)
        for p in sig.parameters.values():
            if _numeric(p) and p.kind != p.VAR_POSITIONAL:
                name = f"{f.__module__.removeprefix('models.')}.{f.__name__}"
                yield pytest.param(f, p.name, id=f"{name}:{p.name}")


#: public functions that check their input themselves (hot paths of the fits: no wrapper)
SELF_CHECKED = {"models.notched.statics.solve_static", "models.notched.statics.solve_static_batch"}


def test_the_package_has_public_functions_and_each_checks_its_input():
    assert len(FUNCTIONS) > 40
    unchecked = [n for f in FUNCTIONS if not getattr(f, "__checked__", False)
                 and (n := f"{f.__module__}.{f.__name__}") not in SELF_CHECKED]
    assert not unchecked, f"public model functions without models.inputs.checked: {unchecked}"


@pytest.mark.parametrize("fn, name", list(_cases()))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, np.array([0.5, math.nan])],
                         ids=["nan", "inf", "-inf", "array-with-nan"])
def test_non_finite_input_is_a_value_error_naming_the_argument(fn, name, bad):
    sig = inspect.signature(fn)
    kwargs = _good_args(sig)
    kwargs[name] = bad
    infinite = name in getattr(fn, "__infinite__", ())
    if infinite and not (isinstance(bad, np.ndarray) or math.isnan(bad)):
        return  # ±inf is a documented value of this argument (e.g. a rigid spring)
    with pytest.raises(ValueError) as ei:
        fn(**kwargs)
    assert name in str(ei.value), str(ei.value)


def test_var_positional_arguments_are_checked_too():
    from models.stiffness import series_stiffness

    with pytest.raises(ValueError, match=r"k\[1\]"):
        series_stiffness(1.0, math.nan)
    assert series_stiffness(2.0, math.inf) == 2.0          # inf: a rigid spring, documented


def test_bcm_coefficients_and_axial_end_refuse_non_finite_input():
    from models import bcm

    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="fx must be finite"):
            bcm.coefficients(bad)
        with pytest.raises(ValueError, match="y must be finite"):
            bcm.axial_end(0.1, bad, 0.0, 0.0)
    c11, c12, c22 = bcm.coefficients(0.0)
    assert (c11, c12, c22) == pytest.approx((4 / 12, 6 / 12, 12 / 12))


def test_a_result_passed_on_must_hold_finite_numbers():
    """An argument annotated with a class (a model result passed to another function) is checked too."""
    import dataclasses

    from models.gccr_bending import bent_shape_m, bent_tip

    tip = bent_tip(0.5, 0.2)
    assert bent_shape_m(tip).shape == (41, 2)
    with pytest.raises(ValueError, match="tip must hold finite numbers"):
        bent_shape_m(dataclasses.replace(tip, y_m=math.nan))
    with pytest.raises(ValueError, match="tip must be a BentTip"):
        bent_shape_m((0.5, 0.1))
