# The deep real-time student (dagger-rti-lab-deep.yml) on the paper's scale: the bare env on the
# paper-wide-full mix (paper-wide on the paper's actuator), 8 envs, episodes of 50 s, a ReLU
# 256x256x256 network; n_timesteps (env steps) / 5 is the number of labels, each one real-time
# NMPC call at the state the student decides on.

UnderactuatedUSV-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    scenario: paper
    mix: paper-wide-full
    max_episode_steps: 2500
    terminate_on_violation: false
  policy_kwargs:
    net_arch: {pi: [256, 256, 256], vf: [8]}
    activation_fn: relu
