# TD3 hyperparameters keyed by env id, in RL Baselines3 Zoo's layout: read as they are by
# `python -m agents.training.train` and by `python -m rl_zoo3.train --conf-file agents/training/hyperparams/td3.yml`
# (rl_zoo3 takes `noise_type` and `noise_std` as its own keys too). The `agents.training.train` section
# holds what only agents.training.train knows (rl_zoo3 ignores it).

UnderactuatedUSV-v0:               # from scratch: the agent's action is the whole force
  n_timesteps: 220000
  policy: MlpPolicy
  n_envs: 2
  env_kwargs:
    scenario: paper
    max_episode_steps: 2500
    terminate_on_violation: false
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"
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

agents.train:
  UnderactuatedUSV-v0:
    checkpoint_freq: 25000
    env_kwargs: {mix: degraded}
    shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.0}
