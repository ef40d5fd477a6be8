# The student of the sweep's distilled-MPC family (kind dagger, agents.training.imitation): the bare env on
# the lab training mix, 4 envs, episodes of 50 s; the student's network (a deterministic mean
# head read from the actor).  On a pilot's dataset (16 000 NMPC labels, about 40 % of each input at
# the actuator's limit, training seed 900) the held-out action MSE was 0.051 for ReLU 256x256 (60
# epochs), 0.060 for tanh 256x256 (60) and 0.104 for tanh 128x128 (30).  n_timesteps caps the
# labelled env steps of a run (iterations x steps_per_iteration of the family's options).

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
