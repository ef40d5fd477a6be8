# SAC hyperparameters keyed by env id, in RL Baselines3 Zoo's layout: read as they are by
# `python -m agents.training.train` and by `python -m rl_zoo3.train --conf-file agents/training/hyperparams/sac.yml`.
# The `agents.train` section holds what only agents.training.train knows (rl_zoo3 ignores it): the
# training distribution (the degraded paper mix of agents.envs: draws of the saturated / noisy /
# mismatch / heavier-load stresses with random severity, and the nominal case), reward shaping
# and checkpoints.

UnderactuatedUSV-ResidualMBC-v0:
  n_timesteps: 220000
  policy: MlpPolicy
  n_envs: 2
  env_kwargs:
    scenario: paper
    max_episode_steps: 2500      # 50 s: the failures of the base controllers come at 13-25 s
    terminate_on_violation: false
    scale: null                  # 5 % of the actuator scale: 100 N, 100 N·m on the paper family
    saturation: null             # what the actuator can produce
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU, log_std_init=-3.0)"
  learning_rate: 3.0e-4
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.01
  use_sde: true
  sde_sample_freq: 8

agents.train:
  UnderactuatedUSV-ResidualMBC-v0:
    checkpoint_freq: 25000
    env_kwargs: {mix: degraded}
    shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.05}
