# Lagrangian-PPO residual around the shipped distilled NMPC student (dagger-rti-held-tight-deep-lab,
# held on the NMPC's 0.1 s schedule): tau = sat(tau_student + 0.3 * actuator.scale * a).  The
# student's errors are short excursions while the bounds shrink; the residual is trained on the
# lab mix to remove them under the cost budget.  A zero residual is the student, float for float.

UnderactuatedUSV-ResidualAgent-v0:
  n_timesteps: 600000
  policy: MlpPolicy
  n_envs: 4
  checkpoint_freq: 100000
  env_kwargs:
    scenario: cybership-lab
    mix: lab
    max_episode_steps: 2500
    terminate_on_violation: false
    base_agent: agents/trained/dagger-rti-held-tight-deep-lab
    scale_fraction: 0.3
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.05}
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -1.5
    ortho_init: true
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
