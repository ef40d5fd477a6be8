"""How an agent is judged: episode metrics and batched evaluation (:mod:`agents.evaluation.evaluate`),
IQM with stratified-bootstrap intervals (:mod:`agents.evaluation.stats`), the benchmark of the
paper's controllers, the MPC and trained agents (:mod:`agents.evaluation.benchmark`), the
generalisation suite (:mod:`agents.evaluation.suites`) and validation (:mod:`agents.evaluation.validate`)."""
