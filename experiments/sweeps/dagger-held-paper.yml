# The student of the distilled-MPC family on the paper's scale (kind dagger, hold 5: the student
# decides every MPC period of 0.1 s): the bare env on the paper-wide training mix, 4 envs,
# episodes of 50 s, a ReLU 256x256 network.  n_timesteps (env steps) / 5 is the number of
# labels, each one IPOPT solve of the honest NMPC at the state the student decides on.

UnderactuatedUSV-v0:
  n_timesteps: 24000
  policy: MlpPolicy
  n_envs: 4
  env_kwargs:
    scenario: paper
    mix: paper-wide
    max_episode_steps: 2500
    terminate_on_violation: false
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [8]}
    activation_fn: relu
