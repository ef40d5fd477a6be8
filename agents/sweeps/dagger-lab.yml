# The student of the sweep's distilled-MPC family (kind dagger, agents.imitation): the bare env on
# the lab training mix, 4 envs, episodes of 50 s; the student's network (a deterministic mean
# head read from the actor).  n_timesteps caps the labelled env steps of a run
# (iterations x steps_per_iteration of the family's options).

UnderactuatedUSV-v0:
  n_timesteps: 60000
  policy: MlpPolicy
  n_envs: 4
  env_kwargs:
    scenario: cybership-lab
    mix: lab
    max_episode_steps: 2500
    terminate_on_violation: false
  policy_kwargs:
    net_arch: {pi: [128, 128], vf: [8]}
    activation_fn: tanh
