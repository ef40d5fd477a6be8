# The held student on the paper's scale taught by the NMPC's real-time mode (kind dagger, hold 5:
# it decides every MPC period of 0.1 s, each decision labelled by a fresh real-time solve at that
# state): the bare env on the paper-wide training mix, 8 envs, episodes of 50 s, a ReLU 256x256
# network; n_timesteps / 5 = 64 000 labels, thirteen times dagger-held-paper.yml's.

UnderactuatedUSV-v0:
  n_timesteps: 320000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    scenario: paper
    mix: paper-wide
    max_episode_steps: 2500
    terminate_on_violation: false
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [8]}
    activation_fn: relu
