# TQC (sb3-contrib) hyperparameters keyed by env id, in RL Baselines3 Zoo's layout: read as they
# are by `python -m agents.training.train` and by `python -m rl_zoo3.train --conf-file agents/training/hyperparams/tqc.yml`.
# A starting point for residual learning around MBC, set like the shipped SAC agent; not tuned,
# no shipped agent uses it.

UnderactuatedUSV-ResidualMBC-v0:
  n_timesteps: 220000
  policy: MlpPolicy
  n_envs: 2
  env_kwargs:
    scenario: paper
    max_episode_steps: 2500
    terminate_on_violation: false
    scale: null
    saturation: null
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU, log_std_init=-3.0, n_critics=2, n_quantiles=25)"
  learning_rate: 3.0e-4
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.01
  top_quantiles_to_drop_per_net: 2
  use_sde: true
  sde_sample_freq: 8

agents.train:
  UnderactuatedUSV-ResidualMBC-v0:
    checkpoint_freq: 25000
    env_kwargs: {mix: degraded}
    shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.05}
