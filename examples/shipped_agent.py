"""A shipped agent beside the controller it was trained around, on a scenario where that
controller leaves the bounds: steps outside them (of 4000) in one seeded 80 s episode.

    python examples/shipped_agent.py
"""

from agents.evaluation.evaluate import evaluate

seeds = [10**9]  # evaluation seeds (never used in training)
for policy in ("mbc", "ppo-residual-mbc-degraded"):
    rows = evaluate(policy, "paper-mismatch", seeds=seeds)
    print(f"{policy:>26}: steps outside the bounds {[int(r['episode_cost']) for r in rows]}")
