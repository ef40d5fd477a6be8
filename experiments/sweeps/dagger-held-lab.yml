# The student of the distilled-MPC family that decides on the NMPC's own schedule (kind dagger,
# option hold: 5 env periods of 0.02 s = the MPC period of 0.1 s): the bare env on the lab
# training mix, 4 envs, episodes of 50 s, a ReLU 256x256 network.  Every label is one IPOPT
# solve at the state the student decides on, so n_timesteps (env steps) / 5 is the number of
# labels and of solves.  A pilot (training seed 1000, 6 400 labels, the budget of
# dagger-lab.yml's family) cost 306-584 steps outside on cybership-lab's 5 evaluation episodes,
# against 323-3335 for the same seed labelled at every env step.

UnderactuatedUSV-v0:
  n_timesteps: 32000
  policy: MlpPolicy
  n_envs: 4
  env_kwargs:
    scenario: cybership-lab
    mix: lab
    max_episode_steps: 2500
    terminate_on_violation: false
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [8]}
    activation_fn: relu
