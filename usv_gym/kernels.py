"""Compiled scalar kernels: the one implementation of the time functions and the barrier.

The reference trajectories, the bounds (4)/(63) and the barrier quantities (10), (19)-(20) are
written once here, per vehicle, with numba; ``usv_gym.references``, ``usv_gym.bounds`` and the
engine call them (the numpy-facing functions there are thin batched wrappers).
Reference kinds: 0 line+ellipse of §5, 1 straight line, 2 circle, 3 figure-eight, 4 fixed point;
-1 marks a user reference, evaluated in Python.
"""

from __future__ import annotations

import math

import numba
import numpy as np

REF_PAPER, REF_LINE, REF_CIRCLE, REF_EIGHT, REF_FIXED, REF_USER = 0, 1, 2, 3, 4, -1
N_REF_PARAMS = 8

# Bound parameter rows: up0, up_inf, low0, low_inf, rate_up, rate_low (each 3 axes).
# Bound value rows:     low, up, dlow, dup, ddlow, ddup.


@numba.njit(cache=True)
def ref_eval(kind, rp, t, out):
    """Write ``η_d, η̇_d, η̈_d`` at ``t`` into ``out`` (9,) for a built-in reference."""
    for j in range(9):
        out[j] = 0.0
    if kind == REF_PAPER:
        t_c, speed, a, b, w = rp[0], rp[1], rp[2], rp[3], rp[4]
        if t <= t_c:
            out[0] = speed * t
            out[3] = speed
        else:
            s = t - t_c
            sn = math.sin(w * s)
            cs = math.cos(w * s)
            out[0] = speed * t_c + a * sn
            out[1] = b - b * cs
            out[2] = w * s
            out[3] = a * w * cs
            out[4] = b * w * sn
            out[5] = w
            out[6] = -a * w * w * sn
            out[7] = b * w * w * cs
    elif kind == REF_LINE:
        x0, y0, speed, hd = rp[0], rp[1], rp[2], rp[3]
        c = math.cos(hd)
        s = math.sin(hd)
        out[0] = x0 + speed * c * t
        out[1] = y0 + speed * s * t
        out[2] = hd
        out[3] = speed * c
        out[4] = speed * s
    elif kind == REF_CIRCLE:
        x0, y0, R, w = rp[0], rp[1], rp[2], rp[3]
        sg = 1.0 if w >= 0 else -1.0
        sn = math.sin(w * t)
        cs = math.cos(w * t)
        out[0] = x0 + sg * R * sn
        out[1] = y0 + sg * R * (1.0 - cs)
        out[2] = w * t
        out[3] = sg * R * w * cs
        out[4] = sg * R * w * sn
        out[5] = w
        out[6] = -sg * R * w * w * sn
        out[7] = sg * R * w * w * cs
    elif kind == REF_EIGHT:
        x0, y0, a, w = rp[0], rp[1], rp[2], rp[3]
        s1 = math.sin(w * t)
        c1 = math.cos(w * t)
        s2 = math.sin(2.0 * w * t)
        c2 = math.cos(2.0 * w * t)
        xd = a * w * c1
        yd = a * w * c2
        xdd = -a * w * w * s1
        ydd = -2.0 * a * w * w * s2
        xddd = -a * w**3 * c1
        yddd = -4.0 * a * w**3 * c2
        # The heading sweeps [-5π/4, π/4]; measured from -π/2 it never meets the branch cut.
        th = math.atan2(yd, xd) + 0.5 * math.pi
        th = math.atan2(math.sin(th), math.cos(th))
        den = xd * xd + yd * yd
        num = xd * ydd - yd * xdd
        out[0] = x0 + a * s1
        out[1] = y0 + 0.5 * a * s2
        out[2] = -0.5 * math.pi + th
        out[3] = xd
        out[4] = yd
        out[5] = num / den
        out[6] = xdd
        out[7] = ydd
        out[8] = ((xd * yddd - yd * xddd) * den - num * 2.0 * (xd * xdd + yd * ydd)) / (den * den)
    elif kind == REF_FIXED:
        out[0] = rp[0]
        out[1] = rp[1]
        out[2] = rp[2]


@numba.njit(cache=True)
def ref_eval_batch(kind, rp, t, out):
    """``ref_eval`` for ``N`` vehicles: ``kind`` (N,), ``rp`` (N, 8), ``t`` (N,), ``out`` (N, 9)."""
    for i in range(t.shape[0]):
        ref_eval(kind[i], rp[i], t[i], out[i])


@numba.njit(cache=True)
def bound_eval(bp, t, out):
    """Bound values (6, 3) at ``t`` from parameters ``bp`` (6, 3): exponential bounds (4)."""
    # One exponential per distinct rate (the paper's bounds share one rate): the same argument
    # gives the same value, so reusing it changes nothing.
    e0 = math.exp(-bp[4, 0] * t)
    for a in range(3):
        eu = e0 if bp[4, a] == bp[4, 0] else math.exp(-bp[4, a] * t)
        el = eu if bp[5, a] == bp[4, a] else math.exp(-bp[5, a] * t)
        au = bp[0, a] - bp[1, a]
        al = bp[2, a] - bp[3, a]
        out[1, a] = au * eu + bp[1, a]
        out[3, a] = -bp[4, a] * au * eu
        out[5, a] = bp[4, a] * bp[4, a] * au * eu
        out[0, a] = al * el + bp[3, a]
        out[2, a] = -bp[5, a] * al * el
        out[4, a] = bp[5, a] * bp[5, a] * al * el


@numba.njit(cache=True)
def bound_low_up(bp, t, low, up):
    """The bounds alone, ``e_low(t)`` into ``low`` (3,) and ``e_up(t)`` into ``up`` (3,): the
    first two rows of :func:`bound_eval`, the same arithmetic (so the same numbers), for callers
    that need no derivatives (the env's constraint report)."""
    e0 = math.exp(-bp[4, 0] * t)
    for a in range(3):
        eu = e0 if bp[4, a] == bp[4, 0] else math.exp(-bp[4, a] * t)
        el = eu if bp[5, a] == bp[4, a] else math.exp(-bp[5, a] * t)
        up[a] = (bp[0, a] - bp[1, a]) * eu + bp[1, a]
        low[a] = (bp[2, a] - bp[3, a]) * el + bp[3, a]


@numba.njit(cache=True)
def bound_eval_batch(bp, t, out):
    for i in range(t.shape[0]):
        bound_eval(bp[i], t[i], out[i])


@numba.njit(cache=True, inline="always")
def barrier(e, low, up, dlow, dup, ddlow, ddup, out):
    """``z`` (10), ``p`` (19), ``l`` (20) and ``∂p/∂e, ∂p/∂t, ∂l/∂e, ∂l/∂t`` into ``out`` (7,)."""
    ia = 1.0 / (low + e)
    ic = 1.0 / (up - e)
    gl = dlow / low
    gu = dup / up
    out[0] = 0.5 * math.log((low + e) * up / (low * (up - e)))
    out[1] = 0.5 * (ia + ic)
    out[2] = 0.5 * (dlow * ia - dup * ic - (gl - gu))
    out[3] = 0.5 * (-ia * ia + ic * ic)
    out[4] = 0.5 * (-dlow * ia * ia - dup * ic * ic)
    out[5] = 0.5 * (-dlow * ia * ia - dup * ic * ic)
    out[6] = 0.5 * (
        ddlow * ia - (dlow * ia) ** 2 - ddup * ic + (dup * ic) ** 2 - (ddlow / low - gl * gl - ddup / up + gu * gu)
    )


@numba.njit(cache=True)
def barrier_batch(e, low, up, dlow, dup, ddlow, ddup, out):
    """``barrier`` over arrays of shape (N, 3); ``out`` is (7, N, 3)."""
    tmp = np.empty(7)
    for i in range(e.shape[0]):
        for a in range(e.shape[1]):
            barrier(e[i, a], low[i, a], up[i, a], dlow[i, a], dup[i, a], ddlow[i, a], ddup[i, a], tmp)
            for k in range(7):
                out[k, i, a] = tmp[k]


@numba.njit(cache=True)
def all_finite(x):
    """Whether every element of the 1-D array ``x`` is finite: ``np.isfinite(x).all()`` in one
    compiled loop (no temporary array; raises no floating-point warnings)."""
    for j in range(x.shape[0]):
        if not math.isfinite(x[j]):
            return False
    return True
