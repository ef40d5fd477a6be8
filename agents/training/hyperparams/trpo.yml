# TRPO, sb3-contrib, hyperparameters keyed by env id, in RL Baselines3 Zoo's layout: read as
# they are by `python -m agents.training.train` and by `python -m rl_zoo3.train --conf-file agents/training/hyperparams/trpo.yml`.
# A starting point for residual learning around MBC, set like the shipped PPO agent; not tuned,
# no shipped agent uses it.

UnderactuatedUSV-ResidualMBC-v0:
  n_timesteps: 1800000
  policy: MlpPolicy
  n_envs: 4
  env_kwargs:
    scenario: paper
    max_episode_steps: 2500
    terminate_on_violation: false
    scale: null
    saturation: null
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-2.0, ortho_init=True)"
  learning_rate: 1.0e-3
  n_steps: 1024
  batch_size: 256
  gamma: 0.99
  gae_lambda: 0.95
  target_kl: 0.01
  n_critic_updates: 10

agents.train:
  UnderactuatedUSV-ResidualMBC-v0:
    checkpoint_freq: 200000
    env_kwargs: {mix: degraded}
    shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.05}
