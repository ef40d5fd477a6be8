"""How an agent is made: SB3 training from the YAML hyperparameters (:mod:`agents.training.train`,
:mod:`agents.training.config`, ``hyperparams/``), Lagrangian PPO (:mod:`agents.training.lagrangian`),
behaviour cloning and DAgger from a controller or the MPC (:mod:`agents.training.imitation`), and
Stable-Baselines3's own pickle files for runs you made yourself (:mod:`agents.training.sb3_files`)."""
