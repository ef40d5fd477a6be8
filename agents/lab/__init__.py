"""How studies are run: sweeps over families and seeds as Ray tasks, resumable, and what they ship
(:mod:`agents.lab.sweep`), each family against its base (:mod:`agents.lab.targets`), and a
student's inference time beside its teacher (:mod:`agents.lab.teacher_timing`)."""
