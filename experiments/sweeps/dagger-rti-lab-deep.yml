# dagger-rti-lab.yml with a deeper student, ReLU 256x256x256: on one training seed's 64 000
# real-time labels, with a fifth held out, its action MSE is 0.088 after 100 epochs against 0.124
# for 256x256 after 60.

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
    net_arch: {pi: [256, 256, 256], vf: [8]}
    activation_fn: relu
