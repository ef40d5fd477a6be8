"""Lagrangian PPO: PPO on the env's reward subject to a budget on the env's ``cost`` (steps outside
the prescribed-performance bounds), by a Lagrange multiplier updated by dual ascent.

The constrained problem ``max_π J_r(π)  s.t.  J_c(π) <= d`` (``J_c`` the expected episode cost,
``d`` the budget) is solved through its Lagrangian ``J_r - λ (J_c - d)``, ``λ >= 0``:

* a separate cost critic ``V_c(s)`` (an MLP on the policy's observation) is fitted by regression to
  the GAE(``γ``, ``λ_GAE``) cost returns of each rollout, the same estimator PPO uses for reward;
* the policy's PPO surrogate uses the combined advantage
  ``A = (Â_r - λ Â_c) / (1 + λ)``, ``Â`` each advantage standardised over the rollout (so ``λ`` weighs
  two unit-scale signals; the ``1 + λ`` keeps the step size of the clipped surrogate);
* after each rollout, dual ascent ``λ <- clip(λ + η_λ (Ĵ_c - d), 0, λ_max)`` with ``Ĵ_c`` the mean
  cost of the episodes that ended in the rollout (no episode ended: ``λ`` unchanged).

The policy is SB3's ``ActorCriticPolicy``; ``LagrangianPPO.load`` restores it with ``λ`` and the
cost critic (:func:`agents.training.sb3_files.model_class` picks the class from ``meta.json``'s
``algo_class``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.utils import obs_as_tensor

from agents.training.train import train

__all__ = ["dual_ascent", "combine_advantages", "gae", "LagrangianPPO", "train_lagrangian", "OPTION_KEYS"]


def dual_ascent(lam: float, mean_cost: float, budget: float, lr: float, lam_max: float = np.inf) -> float:
    """One projected dual-ascent step ``clip(λ + lr (mean_cost - budget), 0, lam_max)``."""
    for name, v in (("lam", lam), ("mean_cost", mean_cost), ("budget", budget), ("lr", lr)):
        if not np.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v!r}")
    return float(np.clip(lam + lr * (mean_cost - budget), 0.0, lam_max))


def _standardise(a: np.ndarray) -> np.ndarray:
    s = a.std()
    return (a - a.mean()) / (s + 1e-8) if s > 0 else np.zeros_like(a)


def combine_advantages(adv_r: np.ndarray, adv_c: np.ndarray, lam: float) -> np.ndarray:
    """``(Â_r - λ Â_c) / (1 + λ)`` with ``Â`` standardised over the rollout (a constant advantage,
    e.g. no cost anywhere, standardises to zero)."""
    if lam < 0:
        raise ValueError(f"lam must be >= 0, got {lam!r}")
    return (_standardise(np.asarray(adv_r, float)) - lam * _standardise(np.asarray(adv_c, float))) / (1.0 + lam)


def gae(
    costs: np.ndarray,
    values: np.ndarray,
    episode_starts: np.ndarray,
    last_values: np.ndarray,
    last_dones: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimates and returns of a ``(n_steps, n_envs)`` signal, with the
    conventions of SB3's ``RolloutBuffer`` (``episode_starts[t]`` marks an obs that began an
    episode; the rollout's last obs is bootstrapped by ``last_values`` unless ``last_dones``)."""
    n = costs.shape[0]
    adv = np.zeros_like(costs, dtype=np.float64)
    last = np.zeros(costs.shape[1])
    for t in reversed(range(n)):
        if t == n - 1:
            nonterminal = 1.0 - last_dones.astype(np.float64)
            nxt = last_values
        else:
            nonterminal = 1.0 - episode_starts[t + 1].astype(np.float64)
            nxt = values[t + 1]
        delta = costs[t] + gamma * nxt * nonterminal - values[t]
        last = delta + gamma * gae_lambda * nonterminal * last
        adv[t] = last
    return adv, adv + values


class _CostRecord:
    """Each step's ``info["cost"]`` over one rollout (bootstrapped on time-limit truncation by the
    cost critic, as SB3 does for reward) and the cost of every episode that ends in it."""

    def __init__(self) -> None:
        self.costs: list[np.ndarray] = []
        self.episode_costs: list[float] = []


#: The keyword arguments LagrangianPPO adds to PPO's (the ``options`` of a sweep family).
OPTION_KEYS = ("cost_budget", "lambda_init", "lambda_lr", "lambda_max", "cost_lr", "cost_net_arch")


class LagrangianPPO(PPO):
    """PPO with a cost budget (see the module docstring).

    Parameters
    ----------
    cost_budget : float
        ``d``, the allowed expected episode cost (steps outside the bounds per episode).
    lambda_init, lambda_lr, lambda_max : float
        Initial multiplier, dual step ``η_λ`` (per unit of episode cost), upper clip.
    cost_lr : float
        Adam step of the cost critic.
    cost_net_arch : sequence of int
        Hidden widths of the cost critic (tanh).
    """

    def __init__(
        self,
        policy,
        env,
        *,
        cost_budget: float = 0.0,
        lambda_init: float = 0.0,
        lambda_lr: float = 0.01,
        lambda_max: float = 100.0,
        cost_lr: float = 3e-4,
        cost_net_arch: tuple[int, ...] = (64, 64),
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        for name, v, lo in (("cost_budget", cost_budget, 0.0), ("lambda_init", lambda_init, 0.0),
                            ("lambda_lr", lambda_lr, 0.0), ("lambda_max", lambda_max, 0.0),
                            ("cost_lr", cost_lr, 0.0)):  # fmt: skip
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < lo:
                raise ValueError(f"{name} must be a finite number >= {lo}, got {v!r}")
        if lambda_init > lambda_max:
            raise ValueError(f"lambda_init = {lambda_init} exceeds lambda_max = {lambda_max}")
        if not cost_net_arch or not all(isinstance(w, int) and w > 0 for w in cost_net_arch):
            raise ValueError(f"cost_net_arch must be positive layer widths, got {cost_net_arch!r}")
        self.cost_budget = float(cost_budget)
        self.lagrange_multiplier = float(lambda_init)
        self.lambda_lr = float(lambda_lr)
        self.lambda_max = float(lambda_max)
        self.cost_lr = float(cost_lr)
        self.cost_net_arch = tuple(int(w) for w in cost_net_arch)
        self.lambda_history: list[float] = []
        super().__init__(policy, env, _init_setup_model=_init_setup_model, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        dim = int(np.prod(self.observation_space.shape))
        layers: list[th.nn.Module] = []
        for w in self.cost_net_arch:
            layers += [th.nn.Linear(dim, w), th.nn.Tanh()]
            dim = w
        layers.append(th.nn.Linear(dim, 1))
        self.cost_critic = th.nn.Sequential(*layers).to(self.device)
        self.cost_optimizer = th.optim.Adam(self.cost_critic.parameters(), lr=self.cost_lr)
        self._running_cost = np.zeros(self.n_envs)
        self._record: _CostRecord | None = None

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        names, other = super()._get_torch_save_params()
        return [*names, "cost_critic", "cost_optimizer"], other

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_record", "_running_cost", "_cost_rollout"]

    def cost_value(self, obs: np.ndarray) -> np.ndarray:
        """``V_c`` of a batch of (already normalised) observations."""
        with th.no_grad():
            x = th.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
            return self.cost_critic(x).squeeze(-1).cpu().numpy().astype(np.float64)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        # SB3 calls this once per env step of a rollout, with the step's infos and dones
        super()._update_info_buffer(infos, dones)
        rec = self._record
        if rec is None or dones is None:
            return
        paid = np.array([float(info["cost"]) for info in infos])
        c = paid.copy()
        for i, done in enumerate(dones):
            if done and infos[i].get("terminal_observation") is not None and infos[i].get("TimeLimit.truncated"):
                c[i] += self.gamma * self.cost_value(infos[i]["terminal_observation"][None])[0]
        self._running_cost += paid
        for i in np.flatnonzero(dones):
            rec.episode_costs.append(float(self._running_cost[i]))
            self._running_cost[i] = 0.0
        rec.costs.append(c)

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        if not hasattr(self, "_running_cost") or len(self._running_cost) != env.num_envs:
            self._running_cost = np.zeros(env.num_envs)
        self._record = rec = _CostRecord()
        try:
            ok = super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        finally:
            self._record = None
        if not ok:
            return ok
        costs = np.stack(rec.costs)  # (n_steps, n_envs)
        buf = rollout_buffer
        obs = buf.observations.reshape(buf.buffer_size * buf.n_envs, -1)
        values = self.cost_value(obs).reshape(buf.buffer_size, buf.n_envs)
        with th.no_grad():
            last_obs = obs_as_tensor(self._last_obs, self.device)
        last_values = self.cost_value(last_obs.cpu().numpy())
        adv_c, ret_c = gae(costs, values, buf.episode_starts, last_values, np.asarray(self._last_episode_starts),
                           self.gamma, self.gae_lambda)  # fmt: skip
        if rec.episode_costs:
            mean_cost = float(np.mean(rec.episode_costs))
            self.lagrange_multiplier = dual_ascent(self.lagrange_multiplier, mean_cost, self.cost_budget,
                                                   self.lambda_lr, self.lambda_max)  # fmt: skip
            self.logger.record("lagrangian/episode_cost", mean_cost)
        self.lambda_history.append(self.lagrange_multiplier)
        self.logger.record("lagrangian/lambda", self.lagrange_multiplier)
        buf.advantages = combine_advantages(buf.advantages, adv_c, self.lagrange_multiplier).astype(np.float32)
        self._cost_rollout = (obs.astype(np.float32), ret_c.reshape(-1).astype(np.float32))
        return ok

    def train(self) -> None:
        super().train()
        obs, ret = self._cost_rollout
        n = len(obs)
        bs = min(int(self.batch_size), n)
        losses = []
        for _ in range(self.n_epochs):
            perm = np.asarray(th.randperm(n))  # torch's generator, seeded by SB3's set_random_seed
            for start in range(0, n, bs):
                idx = perm[start : start + bs]
                x = th.as_tensor(obs[idx], device=self.device)
                y = th.as_tensor(ret[idx], device=self.device)
                loss = th.nn.functional.mse_loss(self.cost_critic(x).squeeze(-1), y)
                self.cost_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.cost_critic.parameters(), self.max_grad_norm)
                self.cost_optimizer.step()
                losses.append(float(loss.detach()))
        self.cost_optimizer.zero_grad(set_to_none=True)
        self.logger.record("lagrangian/cost_value_loss", float(np.mean(losses)))


def train_lagrangian(fam, cfg, *, seed: int, out, resume: bool) -> None:
    """Sweep trainer: ``agents.training.train.train`` with :class:`LagrangianPPO` and the family's options."""
    if cfg.algo != "ppo":
        raise ValueError(f"family {fam.name}: kind lagppo needs algo ppo, got {cfg.algo!r}")
    opts = dict(fam.options)
    bad = set(opts) - set(OPTION_KEYS)
    if bad:
        raise ValueError(f"family {fam.name}: unknown lagppo options {sorted(bad)}; allowed: {list(OPTION_KEYS)}")
    if "cost_net_arch" in opts:
        opts["cost_net_arch"] = tuple(opts["cost_net_arch"])
    argv = ["python", "-m", "agents.lab.sweep", f"family={fam.name}", f"seed={seed}"]
    train(cfg, seed=seed, out=out, resume=resume, progress_bar=False, argv=argv, name=fam.name,
          config_path=fam.config, algo_class=LagrangianPPO, algo_kwargs=opts)  # fmt: skip
