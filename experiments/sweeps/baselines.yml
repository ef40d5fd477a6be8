# The baselines an RL user looks for first: SAC and PPO from scratch and as residuals on MBC, at
# both ship scales, 5 training seeds each, on the budgets of the main sweep (300 000 steps a run,
# four envs, the same time limit, normalisation and shaping: ppo-*.yml and sac-*.yml differ only in
# the learner).  Each family is evaluated only at the scale it was trained for.
# Paper-scale families are evaluated on the paper leaderboard's tasks, lab ones on the lab suite.
#   python -m agents.lab.sweep experiments/sweeps/baselines.yml --out runs/sweep-baselines --workers 1
#   python -m agents.lab.sweep experiments/sweeps/baselines.yml --out runs/sweep-baselines --collect results/sweep-baselines
# The families are trained in this order (all seeds of one before the next), so a stopped sweep has
# whole families first: PPO first, whose runs took 3-12 min of one core of the reference machine, then
# SAC, whose runs took 7-11 min on a quiet core and 28-86 min beside other jobs (one gradient
# step per vector step), then TQC.
name: baselines
seeds: [1000, 2000, 3000, 4000, 5000]
families:
  - name: ppo-residual-mbc-paper
    kind: sb3
    algo: ppo
    env: UnderactuatedUSV-ResidualMBC-v0
    config: ppo-paper.yml
    timesteps: 300000
    scenarios: &paper [paper, paper-noisy, paper-mismatch, paper-2x, paper-4x, paper-limited, paper-saturated,
                       station-keeping]
  - name: ppo-scratch-lab
    kind: sb3
    algo: ppo
    env: UnderactuatedUSV-v0
    config: ppo-lab.yml
    timesteps: 300000
    scenarios: &lab [cybership-lab, lab-figure-eight, lab-fast, lab-slow-line, lab-strong-current, lab-strong-waves,
                     lab-high-noise, lab-damping-low, lab-damping-high, lab-initial-edge]
  - name: ppo-scratch-paper
    kind: sb3
    algo: ppo
    env: UnderactuatedUSV-v0
    config: ppo-paper.yml
    timesteps: 300000
    scenarios: *paper
  - name: sac-residual-mbc-paper
    kind: sb3
    algo: sac
    env: UnderactuatedUSV-ResidualMBC-v0
    config: sac-paper.yml
    timesteps: 300000
    scenarios: *paper
  - name: sac-residual-mbc-lab
    kind: sb3
    algo: sac
    env: UnderactuatedUSV-ResidualMBC-v0
    config: sac-lab.yml
    timesteps: 300000
    scenarios: *lab
  - name: sac-scratch-lab
    kind: sb3
    algo: sac
    env: UnderactuatedUSV-v0
    config: sac-lab.yml
    timesteps: 300000
    scenarios: *lab
  - name: sac-scratch-paper
    kind: sb3
    algo: sac
    env: UnderactuatedUSV-v0
    config: sac-paper.yml
    timesteps: 300000
    scenarios: *paper
  # TQC (sb3-contrib): SAC with distributional critics, as a residual on MBC where SAC's residual
  # is the best learned family at this scale; the config differs from sac-paper.yml only there.
  - name: tqc-residual-mbc-paper
    kind: sb3
    algo: tqc
    env: UnderactuatedUSV-ResidualMBC-v0
    config: tqc-paper.yml
    timesteps: 300000
    scenarios: *paper
evaluation:
  scenarios: [paper]
  episodes: 5
  baselines: [mbc, annc]
  max_steps: null
