"""Session fixtures shared across the baselines tests.

* ``paper_rollout``: one full closed-loop episode per controller on the paper scenario of §5
  (80 s = 4000 steps at the default 0.02 s), with full snapshots at a few samples;
* ``fine_mbc`` / ``fine_annc``: the paper scenario with the plant *and* the controller sampled at
  1 ms (``dt=0.001, substeps=1``) for 21 s, recording the true state and the controller state at
  every sample, for finite differences along the closed-loop trajectory; ``fine(cls, "custom")``
  the same for 5 s with the CUSTOM_* parameters;
* ``custom(cls)``: 10 s of the paper scenario with CUSTOM_MBC / CUSTOM_ANNC (all gains distinct).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from baselines import ANNC, MBC, ANNCParams, MBCParams
from tests.baselines.helpers import ENV_ID, deterministic_disturbance, run

PAPER_STEPS = 4000  # the registered horizon: 80 s at 0.02 s
#: Samples kept in full: t = 0 (observer states far from the truth), 3 s, 5 s (line), 20, 35, 60 s (ellipse).
SNAPSHOTS = (0, 150, 250, 1000, 1750, 3000)
FINE_DT = 1e-3
FINE_STEPS = 21_000

#: Non-default parameters with every gain distinct (so a swapped index in the laws cannot hide behind equal
#: defaults such as K_d2 = diag[2, 2] or K_5 = diag[3, 3]), the other RBF width convention and another grid.
CUSTOM_MBC = MBCParams(k1=(0.15, 0.35, 0.7), k2=(2.5, 4.5), k31=9.0, kd1=2.2, kd2=(1.7, 2.6), eps1=5.5, eps2=3.5,
                       xi1_0=0.3, xi2_0=(8.0, 2.5))  # fmt: skip
CUSTOM_ANNC = ANNCParams(k1=(0.12, 0.11, 0.45), k41=2.1, k5=(2.7, 3.4), gamma=(2.2, 9.0, 4.5),
                         sigma=(0.25, 0.15, 0.35), kd3=3.6, kd4=(2.8, 1.2), kwu=1.9, kwvr=(5.5, 9.5), eps1=5.8,
                         eps2=3.9, xi3_0=-1.5, xi4_0=(5.0, 8.0), u_nodes=8, v_nodes=5, r_nodes=7,
                         width_factor=2.0)  # fmt: skip
CUSTOM_STEPS = 500  # 10 s
CUSTOM_SNAPSHOTS = (0, 100, 250, 499)

_CACHE: dict = {}


def paper(cls):
    """The paper scenario (§5: disturbance, reference, bounds (63), η(0), ν(0)), run once per session."""
    if cls not in _CACHE:
        _CACHE[cls] = run(cls, PAPER_STEPS, snapshots=SNAPSHOTS)
    return _CACHE[cls]


@pytest.fixture(scope="session", params=[MBC, ANNC], ids=["MBC", "ANNC"])
def paper_rollout(request):
    return paper(request.param)


def custom(cls):
    """The paper scenario for 10 s with CUSTOM_MBC / CUSTOM_ANNC."""
    key = ("custom", cls)
    if key not in _CACHE:
        params = CUSTOM_MBC if cls is MBC else CUSTOM_ANNC
        _CACHE[key] = run(cls, CUSTOM_STEPS, params=params, snapshots=CUSTOM_SNAPSHOTS)
    return _CACHE[key]


@dataclass
class FineRun:
    env: Any
    ctrl: Any
    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    x: np.ndarray
    tau_w: np.ndarray  # true disturbance τ_w(t_k), (K, 3)

    @property
    def scenario(self):
        return self.env.unwrapped.scenario

    def index(self, t: float) -> int:
        return int(np.argmin(np.abs(self.t - t)))


def fine(cls, which: str = "paper") -> FineRun:
    """The 1 ms closed loop: §5's gains for 21 s (``"paper"``) or CUSTOM_* for 5 s (``"custom"``)."""
    key = ("fine", cls, which)
    if key not in _CACHE:
        steps = FINE_STEPS if which == "paper" else 5_000
        params = None if which == "paper" else (CUSTOM_MBC if cls is MBC else CUSTOM_ANNC)
        env = gym.make(ENV_ID, dt=FINE_DT, substeps=1, max_episode_steps=steps + 1)
        obs, info = env.reset(seed=0)
        ctrl = cls(env, params)
        t = np.empty(steps)
        eta = np.empty((steps, 3))
        nu = np.empty((steps, 3))
        x = np.empty((steps, ctrl.n_state))
        for k in range(steps):
            action, _ = ctrl.predict(obs)
            t[k], eta[k], nu[k], x[k] = info["t"], info["state"]["eta"], info["state"]["nu"], ctrl.state[0]
            obs, _, term, trunc, info = env.step(action)
            assert not (term or trunc), "the fine paper run must not terminate"
        # The paper's disturbance is a closed-form function of t (no random state).
        dist = deterministic_disturbance(env.unwrapped.scenario)
        tau_w = np.vstack([dist.force(t[k : k + 1], t[k : k + 1]) for k in range(steps)])
        _CACHE[key] = FineRun(env, ctrl, t, eta, nu, x, tau_w)
    return _CACHE[key]


@pytest.fixture(scope="session")
def fine_mbc():
    return fine(MBC)


@pytest.fixture(scope="session")
def fine_annc():
    return fine(ANNC)
