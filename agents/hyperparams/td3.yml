# TD3 hyperparameters keyed by env id (rl-zoo layout); loaded by agents.config.

UnderactuatedUSV-v0:               # from scratch: the agent's action is the whole force
  n_timesteps: 220000
  policy: MlpPolicy
  n_envs: 2
  checkpoint_freq: 25000
  env_kwargs:
    scenario: paper
    mix: degraded
    max_episode_steps: 2500
    terminate_on_violation: false
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.0}
  policy_kwargs: {net_arch: [64, 64], activation_fn: relu}
  learning_rate: 1.0e-3
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  noise_type: normal
  noise_std: 0.1
