"""Is a scenario feasible?  Evidence per scenario, and a verdict that needs a certificate.

    python -m baselines.mpc.feasibility --out DIR [--scenarios NAME ...] [--seeds K | --seed-list S ...]

For every scenario and seed it gathers three kinds of evidence:

(a) **needs**: the steady force and moment the reference asks for, against the actuator's
    limits.  At sample times over the horizon the vessel is put in a steady turn along the
    reference (speed ``U = |η̇_d|``, yaw rate the path's turn rate ``χ̇``), going ahead or astern,
    with the crab angle that balances the sway equation of eq. (1) under the true load; the surge
    and yaw rows then give ``τ_u`` and ``τ_r``.  Where no crab angle balances sway (a sway load at
    rest) there is no steady trim at all.  This ignores the inertial terms, so it is indicative.
(b) **the oracle**: :class:`baselines.mpc.NMPC` with ``oracle=True`` (true model, true state,
    true future load) in closed loop over the whole horizon: steps outside, minimum margin, first
    violation.
(c) **a certificate of infeasibility**, tried when the oracle leaves the bounds in the first
    ``CERT_MAX_WINDOW`` seconds: the open-loop minimum-violation problem from ``t = 0`` over a
    window ending shortly after the oracle's first violation (``CERT_EXTENSIONS``, the shortest
    that certifies), on the env's own time grid (one input per env period, the plant integrated
    exactly as the env does, the constraint checked at every report), solved from several initial
    guesses (zero input, the oracle's inputs, random inputs).  When every start ends with a
    positive least violation the window is certified infeasible in that numerical sense: no
    input sequence the env accepts keeps the errors inside, so none keeps them inside over the
    whole episode.  The rest of a certified scenario's oracle rollout, which only measures how far
    outside it stays, runs on a small solver budget (``INFEASIBLE_BUDGET``).

Verdicts per scenario: ``feasible`` (the oracle stays inside on every seed), ``infeasible``
(every seed certified), ``unclear`` otherwise, with the evidence.  ``feasibility.json`` holds, per
scenario: ``verdict``, ``steps_outside_oracle``, ``min_margin_oracle``, ``first_violation_oracle``,
``needs`` (``force``, ``moment``, ``utilisation``), ``limits``, ``certificate`` and the per-seed
details; ``feasibility.md`` the table.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import casadi as ca
import gymnasium as gym
import numpy as np

import usv_gym  # noqa: F401  (registers the env)
from baselines.mpc import plant as cp
from baselines.mpc.policy import NMPC, NMPCParams, privileged
from usv_gym.cli import run_cli
from usv_gym.dynamics import vessel_rates
from usv_gym.scenarios import SCENARIOS, Scenario, get_scenario

__all__ = [
    "EVAL_SEED0",
    "steady_needs",
    "oracle_rollout",
    "certificate",
    "CertificateResult",
    "assess",
    "verdict",
    "main",
    "cli",
]

#: Seeds ``EVAL_SEED0 + k``: the benchmark's evaluation seeds.
EVAL_SEED0 = 1_000_000_000
#: A window is certified infeasible when the least violation over it exceeds this (fraction of
#: the band's half-width).
CERT_TOL = 1e-3
#: The certificate's window is at most this long (s): it is solved on the env's own time grid.
CERT_MAX_WINDOW = 4.0
#: The certificate's windows end this long after the oracle's first violation (s), tried in turn.
CERT_EXTENSIONS = (0.5, 1.0, 2.0)


def _env(scenario: Scenario, seed: int):
    env = gym.make("UnderactuatedUSV-v0", scenario=scenario, terminate_on_violation=False,
                   max_episode_steps=scenario.horizon_steps)  # fmt: skip
    env.reset(seed=seed)
    return env


# -- (a) the steady needs ---------------------------------------------------------------------------
def _trim(U: float, r: float, tw: np.ndarray, P: np.ndarray, astern: bool) -> tuple[float, float] | None:
    """``(τ_u, τ_r)`` of the steady turn at speed ``U`` and yaw rate ``r`` under the body load
    ``tw``, ahead or astern, with the crab angle of smallest magnitude; ``None`` if no crab angle
    balances the sway equation.

    The rows of eq. (1) come from the env's own compiled right-hand side: with ``τ = 0`` and
    ``ν̇₀`` its rates, row ``k`` of ``M ν̇₀`` is what the actuators must cancel (sway has none, so
    its row must vanish by itself)."""
    m11, m22, m23, m33 = P[0], P[1], P[2], P[3]

    def rows(beta):  # M ν̇ at τ = 0: the surge, sway and yaw rows of eq. (1)
        u = (-1.0 if astern else 1.0) * U * math.cos(beta)
        v = U * math.sin(beta)
        rates = vessel_rates(0.0, u, v, r, 0.0, 0.0, tw[0], tw[1], tw[2], P)
        du, dv, dr = rates[3], rates[4], rates[5]
        return m11 * du, m22 * dv + m23 * dr, m23 * dv + m33 * dr

    def sway(beta):
        return rows(beta)[1]

    if U < 1e-9:
        betas = [0.0] if abs(sway(0.0)) < 1e-9 else []
    else:
        grid = np.linspace(-0.5 * math.pi + 1e-6, 0.5 * math.pi - 1e-6, 721)
        vals = np.array([sway(b) for b in grid])
        betas = []
        for k in np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:])):
            lo, hi = grid[k], grid[k + 1]
            for _ in range(60):  # bisection
                mid = 0.5 * (lo + hi)
                if np.sign(sway(mid)) == np.sign(sway(lo)):
                    lo = mid
                else:
                    hi = mid
            betas.append(0.5 * (lo + hi))
    if not betas:
        return None
    surge, _, yaw = rows(min(betas, key=abs))
    return -surge, -yaw


def steady_needs(scenario: Scenario, seed: int, *, every: float = 0.5, t_from: float = 0.0) -> dict[str, Any]:
    """Evidence (a): the steady ``τ_u, τ_r`` the reference needs from ``t_from`` to the horizon.

    At each sample the better branch (ahead or astern, by utilisation ``max |τ|/cap``) is kept;
    returned are the largest force and moment over the samples, the largest utilisation, and the
    fraction of samples with no steady trim at all.
    """
    env = _env(scenario, seed)
    truth = privileged(env)[0]
    truth.record(scenario.horizon_steps + 1)
    cap = np.asarray(scenario.actuator.cap, dtype=float)
    P = scenario.vessel.packed()
    ts = np.arange(t_from, scenario.horizon + 1e-9, every)
    rv = scenario.reference.evaluate(ts)
    tw = np.empty(3)
    force = moment = util = 0.0
    none = 0
    for k, t in enumerate(ts):
        d, dd = rv.deta[k], rv.ddeta[k]
        U = math.hypot(d[0], d[1])
        r = (d[0] * dd[1] - d[1] * dd[0]) / (U * U) if U > 1e-9 else float(d[2])
        truth.force(float(t), tw)
        best = None
        for astern in (False, True):
            trim = _trim(U, r, tw, P, astern)
            if trim is None:
                continue
            u_k = max(abs(trim[0]) / cap[0], abs(trim[1]) / cap[1])
            if best is None or u_k < best[0]:
                best = (u_k, trim)
        if best is None:
            none += 1
            continue
        util = max(util, best[0])
        force = max(force, abs(best[1][0]))
        moment = max(moment, abs(best[1][1]))
    env.close()
    return {"force": force, "moment": moment, "utilisation": util, "no_trim_fraction": none / len(ts),
            "t_from": t_from, "every": every}  # fmt: skip


# -- (b) the oracle in closed loop ----------------------------------------------------------------
#: Once a scenario is certified infeasible the rest of the oracle's rollout only measures how far
#: outside it stays; every solve is then a minimum-violation problem that seldom converges, so it
#: runs on this budget (IPOPT iterations, CPU seconds) and falls back to the shifted plan beyond it.
INFEASIBLE_BUDGET = (40, 0.25)


class _OracleRun:
    """``NMPC(oracle=True)`` stepping one env, advanced in pieces so the evidence can be gathered
    in order (the first seconds, then a certificate, then the rest of the horizon)."""

    def __init__(self, scenario: Scenario, seed: int, params: NMPCParams | None) -> None:
        self.env = _env(scenario, seed)
        self.obs = self.env.unwrapped.engine.obs[0]
        self.pol = NMPC(self.env, params, oracle=True)
        self.horizon = scenario.horizon_steps
        self.first: float | None  # the first violation's time, once there is one
        self.steps, self.outside, self.first, self.min_margin = 0, 0, None, math.inf
        self.taus: list[np.ndarray] = []
        self.budget_from: float | None = None

    def advance(self, n: int, progress=None) -> None:
        for _ in range(min(n, self.horizon - self.steps)):
            a, _ = self.pol.predict(self.obs)
            self.obs, _, _, _, info = self.env.step(a)
            self.steps += 1
            self.taus.append(info["tau"])
            self.min_margin = min(self.min_margin, float(np.min(info["margin"])))
            if info["violation"]:
                self.outside += 1
                if self.first is None:
                    self.first = float(info["t"])
            if progress is not None:
                progress(1)

    def rebudget(self, max_iter: int, max_cpu_time: float) -> None:
        """Solve on a smaller budget from now on (same problem, so the warm start still fits)."""
        p = self.pol.params
        # A short-budget solve after a plan outside the band (violated_budget) is capped by these too.
        self.pol.set_params(
            replace(p, max_iter=min(p.max_iter, max_iter), max_cpu_time=min(p.max_cpu_time, max_cpu_time))
        )
        self.budget_from = self.steps * float(self.env.unwrapped.scenario.dt)

    def result(self) -> dict[str, Any]:
        self.env.close()
        return {
            "steps": self.steps, "steps_outside": self.outside, "first_violation": self.first,
            "min_margin": self.min_margin, "max_abs_tau": np.abs(np.asarray(self.taus)).max(axis=0).tolist(),
            "fallbacks": self.pol.n_fallbacks, "solve_time": self.pol.solve_time_stats(),
            "reduced_budget_from": self.budget_from, "tau": np.asarray(self.taus),
        }  # fmt: skip


def oracle_rollout(scenario: Scenario, seed: int, *, params: NMPCParams | None = None, max_steps: int | None = None,
                   progress=None) -> dict[str, Any]:  # fmt: skip
    """Evidence (b): ``NMPC(oracle=True)`` over the horizon; the applied inputs are kept for (c)."""
    run = _OracleRun(scenario, seed, params)
    run.advance(scenario.horizon_steps if max_steps is None else max_steps, progress)
    return run.result()


# -- (c) the certificate ---------------------------------------------------------------------------
@dataclass(frozen=True)
class CertificateResult:
    """The least violation over a window from each initial guess (``certified``: all positive)."""

    window: float  # s
    least_violation: tuple[float, ...]  # per guess: largest slack of the optimum
    statuses: tuple[str, ...]
    certified: bool


def certificate(scenario: Scenario, seed: int, window: float, *, guesses: Sequence[np.ndarray] = (),
                n_random: int = 1, max_iter: int = 500) -> CertificateResult:  # fmt: skip
    """Evidence (c): the open-loop minimum-violation problem from ``t = 0`` over ``window``.

    One input per env period, held, the plant of eq. (1) integrated as the env does (RK4 with
    the scenario's substeps, the true load at every stage), the band checked at every report::

        min Σ_k Σ_i s_ik  s.t.  (e_ik + e_low_i(t_k))/w_ik + s_ik ≥ 0,  (e_up_i(t_k) - e_ik)/w_ik + s_ik ≥ 0,
                              s ≥ 0,  |τ| ≤ cap

    solved from the zero input, from each of ``guesses`` ((K, 2) applied inputs, e.g. the
    oracle's) and from ``n_random`` random input sequences.
    """
    env = _env(scenario, seed)
    truth = privileged(env)[0]
    K = int(round(window / scenario.dt))
    truth.record(K + 1)
    x0 = truth.state()
    env.close()
    dt, ns = scenario.dt, scenario.substeps
    F = cp.period_function(dt, ns, sampled=True)
    offsets = cp.stage_offsets(dt, ns)
    nt = offsets.shape[0]
    tw = np.empty((K, nt, 3))
    for k in range(K):
        for m in range(nt):
            truth.force(k * dt + offsets[m], tw[k, m])
    tn = dt * np.arange(1, K + 1)
    ref = scenario.reference.evaluate(tn).eta
    b = scenario.bounds.evaluate(tn)
    w_half = 0.5 * (b.low + b.up)
    P = scenario.vessel.packed()
    cap = np.asarray(scenario.actuator.cap, dtype=float)
    U = ca.SX.sym("U", 2, K)
    X = ca.SX.sym("X", 6, K)
    S = ca.SX.sym("S", 3, K)
    J: ca.SX | int
    x: ca.SX | ca.DM
    g, J, x = [], 0, ca.DM(x0)
    for k in range(K):
        g.append(X[:, k] - F(x, U[:, k], P, ca.DM(tw[k].T)))
        e = X[:3, k] - ref[k]
        g.append((e + b.low[k]) / w_half[k] + S[:, k])
        g.append((b.up[k] - e) / w_half[k] + S[:, k])
        J += ca.sum1(S[:, k]) + ca.sumsqr(S[:, k])  # zero exactly when the window is feasible
        x = X[:, k]
    nlp: dict[str, Any] = {"x": ca.vertcat(ca.vec(U), ca.vec(X), ca.vec(S)), "f": J, "g": ca.vertcat(*g)}
    solver = ca.nlpsol("certificate", "ipopt", nlp, {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                                                     "ipopt.max_iter": max_iter, "ipopt.tol": 1e-8,
                                                     "ipopt.mu_strategy": "adaptive"})  # fmt: skip
    lbg = np.zeros(12 * K)
    ubg = np.tile(np.r_[np.zeros(6), np.full(6, np.inf)], K)
    lbx = np.concatenate([-np.tile(cap, K), np.full(6 * K, -np.inf), np.zeros(3 * K)])
    ubx = np.concatenate([np.tile(cap, K), np.full(9 * K, np.inf)])
    rng = np.random.default_rng(seed)
    starts = [np.zeros((K, 2))] + [np.clip(np.asarray(gs, dtype=float)[:K], -cap, cap) for gs in guesses]
    for _ in range(n_random):
        blocks = rng.uniform(-1, 1, (K // 10 + 1, 2)) * cap
        starts.append(np.repeat(blocks, 10, axis=0)[:K])
    least, statuses = [], []
    for U0 in starts:
        if U0.shape[0] < K:
            U0 = np.vstack([U0, np.zeros((K - U0.shape[0], 2))])
        # The initial states: the rollout of the guessed inputs, so the guess satisfies the dynamics.
        X0, xk = np.empty((K, 6)), x0
        for k in range(K):
            xk = np.asarray(F(xk, U0[k], P, tw[k].T)).ravel()
            X0[k] = xk
        e0 = X0[:, :3] - ref
        s0 = np.maximum(0.0, np.maximum(-(e0 + b.low) / w_half, -(b.up - e0) / w_half))
        sol = solver(x0=np.concatenate([U0.ravel(), X0.ravel(), s0.ravel()]), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        s_opt = np.asarray(sol["x"]).ravel()[8 * K :]
        least.append(float(s_opt.max()))
        statuses.append(str(solver.stats().get("return_status", "")))
    # Every start must end above the tolerance, and at least two of them at a converged optimum.
    converged = sum(st in ("Solve_Succeeded", "Solved_To_Acceptable_Level") for st in statuses)
    certified = converged >= 2 and min(least) > CERT_TOL
    return CertificateResult(window=window, least_violation=tuple(least), statuses=tuple(statuses),
                             certified=certified)  # fmt: skip


# -- the verdict -----------------------------------------------------------------------------------
def verdict(per_seed: Sequence[dict[str, Any]]) -> str:
    """``feasible`` if the oracle stayed inside on every seed, ``infeasible`` if every seed has a
    certificate, ``unclear`` otherwise."""
    if all(s["oracle"]["steps_outside"] == 0 for s in per_seed):
        return "feasible"
    if all(s.get("certificate") is not None and s["certificate"]["certified"] for s in per_seed):
        return "infeasible"
    return "unclear"


def assess(scenario: Scenario | str, seeds: Sequence[int], *, params: NMPCParams | None = None,
           progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """All evidence and the verdict for one scenario over ``seeds``."""
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    per_seed: list[dict[str, Any]] = []
    for seed in seeds:
        t0 = time.perf_counter()
        needs = steady_needs(sc, seed, t_from=min(10.0, sc.horizon))
        bar = _Progress(f"{sc.name} seed {seed}: oracle", sc.horizon_steps, enabled=progress)
        run = _OracleRun(sc, seed, params)
        # The first seconds first: an early violation asks for a certificate, and a certified
        # scenario's remaining rollout runs on a small budget (see INFEASIBLE_BUDGET).
        run.advance(int(round(CERT_MAX_WINDOW / sc.dt)), bar)
        cert = None
        if run.first is not None and run.first <= CERT_MAX_WINDOW:
            # The shortest window past the first violation that certifies: an infeasible prefix makes
            # the episode infeasible, and a short window is the easier problem for the solver.
            for extra in CERT_EXTENSIONS:
                window = min(CERT_MAX_WINDOW, run.first + extra)
                if progress:
                    print(f"{sc.name} seed {seed}: certificate over [0, {window:g}] s", file=sys.stderr, flush=True)
                c = certificate(sc, seed, window, guesses=[np.asarray(run.taus)])
                if c.certified or window >= CERT_MAX_WINDOW:
                    break
            cert = {"window": c.window, "least_violation": list(c.least_violation), "statuses": list(c.statuses),
                    "certified": c.certified}  # fmt: skip
            if c.certified:
                run.rebudget(*INFEASIBLE_BUDGET)
        run.advance(sc.horizon_steps, bar)
        bar.close()
        orc = run.result()
        orc = {k: v for k, v in orc.items() if k != "tau"}
        per_seed.append({"seed": seed, "needs": needs, "oracle": orc, "certificate": cert,
                         "wall_s": time.perf_counter() - t0})  # fmt: skip
    v = verdict(per_seed)
    cap = sc.actuator.cap
    firsts = [s["oracle"]["first_violation"] for s in per_seed if s["oracle"]["first_violation"] is not None]
    return {
        "scenario": sc.name,
        "verdict": v,
        "steps_outside_oracle": [s["oracle"]["steps_outside"] for s in per_seed],
        "min_margin_oracle": min(s["oracle"]["min_margin"] for s in per_seed),
        "first_violation_oracle": min(firsts) if firsts else None,
        "needs": {
            "force": max(s["needs"]["force"] for s in per_seed),
            "moment": max(s["needs"]["moment"] for s in per_seed),
            "utilisation": max(s["needs"]["utilisation"] for s in per_seed),
            "no_trim_fraction": max(s["needs"]["no_trim_fraction"] for s in per_seed),
        },
        "limits": {"force": cap[0], "moment": cap[1]},
        "certificate": [s["certificate"] for s in per_seed],
        "seeds": list(seeds),
        "per_seed": per_seed,
        "evidence": _evidence(v, per_seed),
    }


def _evidence(v: str, per_seed: Sequence[dict[str, Any]]) -> str:
    if v == "feasible":
        return "the oracle stayed inside the bounds on every seed"
    if v == "infeasible":
        worst = min(min(s["certificate"]["least_violation"]) for s in per_seed)
        w = per_seed[0]["certificate"]["window"]
        return f"certified on every seed: least violation >= {worst:.3g} over [0, {w:g}] s from every start"
    parts = []
    for s in per_seed:
        o, c = s["oracle"], s["certificate"]
        if o["steps_outside"] == 0:
            parts.append(f"seed {s['seed']}: held")
        elif c is None:
            parts.append(f"seed {s['seed']}: oracle outside from {o['first_violation']:.2f} s, no certificate "
                         f"(first violation later than {CERT_MAX_WINDOW:g} s)")  # fmt: skip
        else:
            parts.append(f"seed {s['seed']}: oracle outside from {o['first_violation']:.2f} s, window not certified "
                         f"(least violation {min(c['least_violation']):.3g})")  # fmt: skip
    return "; ".join(parts)


class _Progress:
    """A tqdm bar when tqdm is there (it is with the RL extra), else a few plain lines."""

    def __init__(self, desc: str, total: int, *, enabled: bool) -> None:
        self.bar = None
        self.enabled = enabled
        if not enabled:
            return
        try:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="step", leave=False)
        except ImportError:
            print(desc, file=sys.stderr, flush=True)

    def __call__(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def table(results: Sequence[dict[str, Any]]) -> str:
    """The Markdown table of :func:`assess` results."""
    lines = [
        "| scenario | verdict | steps outside (oracle, per seed) | min margin | first violation (s) | "
        "steady needs τ_u / τ_r | limits | evidence |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        n, lim = r["needs"], r["limits"]
        first = "-" if r["first_violation_oracle"] is None else f"{r['first_violation_oracle']:.2f}"
        need = f"{n['force']:.3g} N / {n['moment']:.3g} N·m"
        if n["no_trim_fraction"] > 0:
            need += f" (no steady trim at {100 * n['no_trim_fraction']:.0f} % of samples)"
        lines.append(
            f"| {r['scenario']} | **{r['verdict']}** | {r['steps_outside_oracle']} | {r['min_margin_oracle']:.3g} | "
            f"{first} | {need} | {lim['force']:.3g} N / {lim['moment']:.3g} N·m | {r['evidence']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.mpc.feasibility", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="output directory")
    ap.add_argument("--scenarios", nargs="+", default=None, help="scenario names (default: all registered)")
    ap.add_argument("--seeds", type=int, default=2, help="number of evaluation seeds (1e9 + k)")
    ap.add_argument("--seed-list", type=int, nargs="+", default=None, help="explicit seeds instead of --seeds")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    names = a.scenarios or sorted(SCENARIOS)
    for n in names:
        if n not in SCENARIOS:
            ap.error(f"unknown scenario {n!r}; choose from {sorted(SCENARIOS)}")
    if a.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {a.seeds}")
    seeds = a.seed_list or [EVAL_SEED0 + k for k in range(a.seeds)]
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "feasibility.json"
    done: dict[str, Any] = json.loads(path.read_text()) if path.exists() else {}
    for n in names:
        if n in done and done[n]["seeds"] == seeds:  # resumable: finished scenarios are kept
            print(f"{n}: {done[n]['verdict']} (kept from {path})", flush=True)
            continue
        r = assess(n, seeds, progress=not a.no_progress)
        done[n] = r
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(done, indent=1, default=float))
        tmp.replace(path)
        print(f"{n}: {r['verdict']} ({r['evidence']})", flush=True)
    ordered = [done[n] for n in names]
    (a.out / "feasibility.md").write_text(table(ordered))
    print(table(ordered))
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m baselines.mpc.feasibility")


if __name__ == "__main__":
    raise SystemExit(cli())
