"""The paper's Algorithm 1 literally: the reference the fast notched kernels must equal.

002 Algorithm 1: start straight, then repeat — tensions from the current joint angles
(eq 29 with the tension ratio of `models.notched.friction`), every joint's cable force and
moment (eq 22–27), every joint's beam end from the BCM (`models.bcm.beam_end`, eq 30–32) —
until the joint angles change by less than tol_rad. All joints are updated together (Jacobi),
no relaxation, no warm start: slow (tens of evaluations) but nothing in it is a shortcut.
Used by tests/models/test_notched_kernels.py; not for production use.
"""

from __future__ import annotations

import numpy as np

from models.bcm import beam_end
from models.inputs import checked
from models.notched._checks import ConvergenceError
from models.notched.friction import tension_ratio
from models.notched.params import NotchedParams, _params

__all__ = ["algorithm1"]


@checked
def algorithm1(drive_force_n: float, params: NotchedParams | None = None, *, mu: float | None = None,
               direction: str = "forward", friction_model: str = "node", tol_rad: float = 1e-13,
               max_iter: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """(θ_i (n,), beam ends (n, 2) = (lateral X_i, axial Z_i) in m) by plain fixed-point iteration."""
    p = _params(params)
    mu = p.mu if mu is None else float(mu)
    l, rc, ei, n = p.beam_length_m, p.cable_offset_m, p.ei_nm2, p.n_joints
    t = p.beam_thickness_m / l
    th = np.zeros(n)
    x = np.zeros(n)
    z = np.full(n, l)
    for _ in range(max_iter):
        k = np.array([tension_ratio(0.5 * a, mu, direction, model=friction_model) for a in th])
        F = np.empty(n)
        F[0] = k[0] * float(drive_force_n)  # the W_0 turn into joint 1
        for i in range(1, n):
            F[i] = k[i - 1] * k[i] * F[i - 1]  # U_{i-1} and W_{i-1} turns (eq 29)
        ux = rc * (1.0 - np.cos(th)) - x  # U_i − W_{i−1} in joint i's base frame (eq 22–26)
        uz = rc * np.sin(th) - z
        nrm = np.hypot(ux, uz)
        fx_, fz_ = F * ux / nrm, F * uz / nrm
        moment = -rc * np.sin(th) * fx_ - rc * np.cos(th) * fz_  # (U_i − O_i′) × F_i (eq 27)
        xb, yb, tb = beam_end(-fz_ * l * l / ei, fx_ * l * l / ei, moment * l / ei, t, max_deflection=None)
        done = np.max(np.abs(tb - th)) < tol_rad
        th, x, z = np.asarray(tb, dtype=float), np.asarray(yb) * l, np.asarray(xb) * l
        if done:
            return th, np.stack([x, z], axis=1)
    raise ConvergenceError(f"algorithm1: not converged to {tol_rad:g} rad in {max_iter} iterations")
