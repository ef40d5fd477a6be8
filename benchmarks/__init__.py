"""Whole-stack benchmarks of usv-gym (not part of the installed package): throughput of the
engine, the envs and the controllers (:mod:`benchmarks.throughput`), soaks
(:mod:`benchmarks.soak`), rendering rate (:mod:`benchmarks.render`) and the MPC's two modes
side by side (:mod:`benchmarks.mpc_modes`).  Run from the repository's root:
``python -m benchmarks.throughput --quick``."""
