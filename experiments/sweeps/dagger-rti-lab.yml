# The distilled-MPC student taught by the NMPC's real-time mode (kind dagger, hold 5: it decides
# every MPC period of 0.1 s and each decision is labelled by a fresh real-time solve at that
# state): the bare env on the lab training mix, 8 envs, episodes of 50 s, a ReLU 256x256
# network.  A real-time call costs about an eighth of an IPOPT solve, so a run of the same wall
# time labels ten times as many states: n_timesteps / 5 = 64 000 labels.

UnderactuatedUSV-v0:
  n_timesteps: 320000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    scenario: cybership-lab
    mix: lab
    max_episode_steps: 2500
    terminate_on_violation: false
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [8]}
    activation_fn: relu
