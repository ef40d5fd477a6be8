# PPO hyperparameters keyed by env id, in RL Baselines3 Zoo's layout: read as they are by
# `python -m agents.training.train` and by `python -m rl_zoo3.train --conf-file agents/training/hyperparams/ppo.yml`.
# The `agents.train` section holds what only agents.training.train knows (rl_zoo3 ignores it): the
# training distribution, reward shaping and checkpoints.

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
  learning_rate: 3.0e-4
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5

UnderactuatedUSV-ResidualANNC-v0:
  n_timesteps: 2000000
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
  learning_rate: 3.0e-4
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5

# From scratch on the bare env (the agent's action is the whole force): a starting point, not
# tuned; no shipped agent uses it.
UnderactuatedUSV-v0:
  n_timesteps: 1000000
  policy: MlpPolicy
  n_envs: 4
  env_kwargs:
    scenario: paper
    max_episode_steps: 2500
    terminate_on_violation: false
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-1.0)"
  learning_rate: 3.0e-4
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5

agents.train:
  UnderactuatedUSV-ResidualMBC-v0:
    checkpoint_freq: 200000
    env_kwargs: {mix: degraded}
    shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.05}
  UnderactuatedUSV-ResidualANNC-v0:
    checkpoint_freq: 200000
    env_kwargs: {mix: degraded}
    shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.05}
  UnderactuatedUSV-v0:
    checkpoint_freq: 200000
    env_kwargs: {mix: degraded}
    shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.0}
