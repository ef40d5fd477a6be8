# dagger-rti-lab-deep.yml on the lab-ship mix (agents.envs.mixes): every draw has the lab's actuator
# and controller model, so the teacher's normalised action is a function of the observation; the
# lab mix draws another actuator limit in half its episodes, which the observation does not show.
UnderactuatedUSV-v0:
  n_timesteps: 320000
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:
    scenario: cybership-lab
    mix: lab-ship
    max_episode_steps: 2500
    terminate_on_violation: false
  policy_kwargs:
    net_arch: {pi: [256, 256, 256], vf: [8]}
    activation_fn: relu
