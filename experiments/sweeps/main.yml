# The learned-policy sweep: every family trained with 5 seeds, evaluated on its benchmark
# scenarios and its generalisation suite (agents.evaluation.suites, never trained on) over 5 evaluation
# episodes, beside MBC and ANNC; aggregated with IQM and 95 % stratified-bootstrap intervals.
#   python -m agents.lab.sweep experiments/sweeps/main.yml --out runs/sweep-main --workers 2
# Families are trained in this order (all seeds of one before the next); a finished run is
# evaluated before the next training starts.  300 000 steps per run: about 20 min of one core of
# the reference machine under load.
name: main
seeds: [1000, 2000, 3000, 4000, 5000]
families:
  - name: lagppo-residual-mbc-lab
    ship: true
    kind: lagppo
    algo: ppo
    env: UnderactuatedUSV-ResidualMBC-v0
    config: ppo-lab.yml
    timesteps: 300000
    options: {cost_budget: 10.0, lambda_init: 1.0, lambda_lr: 0.002, lambda_max: 20.0}
    scenarios: &lab [cybership-lab, lab-figure-eight, lab-fast, lab-slow-line, lab-strong-current, lab-strong-waves,
                     lab-high-noise, lab-damping-low, lab-damping-high, lab-initial-edge]
  - name: ppo-residual-mbc-lab
    ship: true
    kind: sb3
    algo: ppo
    env: UnderactuatedUSV-ResidualMBC-v0
    config: ppo-lab.yml
    timesteps: 300000
    scenarios: *lab
  - name: lagppo-residual-mbc-paper
    ship: true
    kind: lagppo
    algo: ppo
    env: UnderactuatedUSV-ResidualMBC-v0
    config: ppo-paper.yml
    timesteps: 300000
    options: {cost_budget: 10.0, lambda_init: 1.0, lambda_lr: 0.002, lambda_max: 20.0}
    scenarios: &paper [paper, paper-limited, paper-saturated, paper-noisy, paper-mismatch, paper-2x, paper-4x,
                       paper-figure-eight, paper-fast, paper-strong-current, paper-strong-waves, paper-6x,
                       paper-high-noise, paper-damping-low, paper-damping-high, paper-initial-edge, cybership-lab]
  - name: dagger-nmpc-lab
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-lab.yml
    timesteps: 32000
    # behaviour cloning from the honest NMPC (round 0, beta 1), then 3 DAgger rounds with the NMPC
    # shadowing the student's states (beta 0.5, 0.25, 0.125); 8 000 labelled steps a round, one
    # IPOPT solve per 5 of them (the MPC period 0.1 s): about 6 400 solves a run
    options: {expert: nmpc, iterations: 4, steps_per_iteration: 8000, beta0: 1.0, beta_decay: 0.5, epochs: 40,
              batch_size: 256, lr: 0.001}
    scenarios: *lab
  - name: dagger-nmpc-held-lab
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-held-lab.yml
    timesteps: 32000
    # the student decides every MPC period (hold 5) and only its decisions are labelled: behaviour
    # cloning on 1 280 fresh NMPC solves, then 4 DAgger rounds of 1 280 (beta 0.5 ... 0.0625);
    # 6 400 solves a run, as many as dagger-nmpc-lab's.  120 epochs a round: on the pilot's 6 400
    # labels (80/20 split) the held-out action MSE was 0.116 after 40 epochs, 0.061 after 200.
    options: {expert: nmpc, iterations: 5, steps_per_iteration: 6400, beta0: 1.0, beta_decay: 0.5, epochs: 120,
              batch_size: 256, lr: 0.001, hold: 5}
    scenarios: *lab
  - name: dagger-nmpc-held-tight-lab
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-held-lab.yml
    timesteps: 32000
    # dagger-nmpc-held-lab with a teacher that keeps a wider predicted margin (tighten 0.15, the
    # default 0.05): the honest NMPC so tightened still holds cybership-lab (0 steps outside on
    # evaluation seed 1e9, 5th-percentile margin 0.15; at 0.2 it no longer does: 82, 351 at 0.3), and its
    # student has three times the room for its imitation error
    options: {expert: nmpc, expert_params: {tighten: 0.15}, iterations: 5, steps_per_iteration: 6400, beta0: 1.0,
              beta_decay: 0.5, epochs: 120, batch_size: 256, lr: 0.001, hold: 5}
    scenarios: *lab
  - name: ppo-residual-mbc-degraded
    ship: true
    kind: sb3
    algo: ppo
    env: UnderactuatedUSV-ResidualMBC-v0
    # the recipe of the first single-seed residual agent (agents/training/hyperparams/ppo.yml: the degraded
    # paper mix, full-cap residual, 1.8 M steps), now over the sweep's 5 seeds
    timesteps: 1800000
    scenarios: *paper
  - name: dagger-nmpc-held-paper
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-held-paper.yml
    timesteps: 24000
    # the held student of dagger-nmpc-held-lab on the paper-wide mix: behaviour cloning on 1 200
    # NMPC solves, then 3 DAgger rounds of 1 200; 4 800 solves a run
    options: {expert: nmpc, iterations: 4, steps_per_iteration: 6000, beta0: 1.0, beta_decay: 0.5, epochs: 120,
              batch_size: 256, lr: 0.001, hold: 5}
    scenarios: *paper
  - name: dagger-nmpc-held-tight-obs-lab
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-held-lab.yml
    timesteps: 32000
    # dagger-nmpc-held-tight-lab whose student also reads what its teacher decides on beyond the
    # observation: the NMPC's load estimate and the last applied input (agents.envs.observer); on the
    # first 1 280 labels of training seed 3000 the fitted action MSE was 0.045 against 0.095 without
    options: {expert: nmpc, expert_params: {tighten: 0.15}, observer: true, iterations: 5, steps_per_iteration: 6400,
              beta0: 1.0, beta_decay: 0.5, epochs: 120, batch_size: 256, lr: 0.001, hold: 5}
    scenarios: *lab
  - name: lagppo-scratch-lab
    ship: true
    kind: lagppo
    algo: ppo
    env: UnderactuatedUSV-v0
    config: ppo-lab.yml
    timesteps: 300000
    options: {cost_budget: 10.0, lambda_init: 1.0, lambda_lr: 0.002, lambda_max: 20.0}
    scenarios: *lab
  - name: dagger-rti-held-tight-lab
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-rti-lab.yml
    timesteps: 320000
    # dagger-nmpc-held-tight-lab taught by the NMPC's real-time mode (solver rti, the same
    # tightening 0.15: on cybership-lab's evaluation seeds 10^9 ... 10^9 + 3 it keeps 0, 0, 0 and
    # 35 steps outside, about 7 ms a call): ten times the labels in less wall time, behaviour
    # cloning on 8 000 solves, then 7 DAgger rounds of 8 000 (beta 0.5 ... 0.0078); 64 000 a run
    options: {expert: nmpc, expert_params: {tighten: 0.15, solver: rti}, iterations: 8, steps_per_iteration: 40000,
              beta0: 1.0, beta_decay: 0.5, epochs: 60, batch_size: 256, lr: 0.001, hold: 5}
    scenarios: *lab
  - name: dagger-rti-held-tight-deep-lab
    ship: true
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-rti-lab-deep.yml
    timesteps: 320000
    # dagger-rti-held-tight-lab with a 256x256x256 student fitted for 100 epochs a round: its
    # errors are one excursion while the bounds shrink, which a closer fit of the teacher narrows
    options: {expert: nmpc, expert_params: {tighten: 0.15, solver: rti}, iterations: 8, steps_per_iteration: 40000,
              beta0: 1.0, beta_decay: 0.5, epochs: 100, batch_size: 256, lr: 0.001, hold: 5}
    scenarios: *lab
  - name: dagger-rti-held-tight-deep-preview-lab
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-rti-lab-deep.yml
    timesteps: 320000
    # dagger-rti-held-tight-deep-lab whose student also reads the reference over the teacher's
    # 3 s horizon (agents.envs.preview): the lab mix draws the line-ellipse switch in U(5, 15) s, the
    # teacher turns before it, and the students' first excursions come in the 3 s before it
    options: {expert: nmpc, expert_params: {tighten: 0.15, solver: rti}, iterations: 8, steps_per_iteration: 40000,
              beta0: 1.0, beta_decay: 0.5, epochs: 100, batch_size: 256, lr: 0.001, hold: 5,
              preview: [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]}
    scenarios: *lab
  - name: dagger-rti-held-tight-deep-ship-lab
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-rti-lab-ship-deep.yml
    timesteps: 320000
    # dagger-rti-held-tight-deep-lab on the lab-ship mix: in the lab mix half the episodes draw
    # another actuator limit (an action of 1 is that limit) and half give the teacher a wrong
    # damping, neither of which the student observes, so its least-squares fit averages the
    # teacher's normalised actions over them; lab-ship keeps the lab's actuator and model and
    # puts the model error in the true hull
    options: {expert: nmpc, expert_params: {tighten: 0.15, solver: rti}, iterations: 8, steps_per_iteration: 40000,
              beta0: 1.0, beta_decay: 0.5, epochs: 100, batch_size: 256, lr: 0.001, hold: 5}
    scenarios: *lab
  - name: dagger-rti-held-deep-paper
    ship: true
    kind: dagger
    algo: ppo
    env: UnderactuatedUSV-v0
    config: dagger-rti-paper-deep.yml
    timesteps: 200000
    # the deep real-time student on the paper's scale, where dagger-nmpc-held-paper's 4 800 IPOPT
    # labels leave its seeds far apart: behaviour cloning on 8 000 real-time solves, then 4 DAgger
    # rounds of 8 000 (40 000 a run), on paper-wide-full (the paper's actuator: lowered limits
    # multiply the calls handed to IPOPT); a call's IPOPT rescue is capped at 1 s of CPU (its
    # shifted plan applies past it).  The paper's calls cost about twice the lab's (a round's
    # collection 200-290 s, two runs side by side), so the lab recipe's 8 rounds would take a run
    # to about 40 min; with 5 the runs took 1343-1870 s of CPU (two of five past 30 min)
    options: {expert: nmpc, expert_params: {solver: rti, max_cpu_time: 1.0}, iterations: 5,
              steps_per_iteration: 40000, beta0: 1.0, beta_decay: 0.5, epochs: 100, batch_size: 256, lr: 0.001,
              hold: 5}
    scenarios: *paper
  - name: lagppo-residual-student-lab
    ship: true
    kind: lagppo
    algo: ppo
    env: UnderactuatedUSV-ResidualAgent-v0
    config: lagppo-student-lab.yml
    timesteps: 600000
    # a Lagrangian residual around the shipped student of dagger-rti-held-tight-deep-lab (the
    # base is that directory, carried inside each trained agent): the student's imitation errors
    # are short excursions in the transient, which a correction of 0.3 of the actuator can undo
    options: {cost_budget: 2.0, lambda_init: 1.0, lambda_lr: 0.002, lambda_max: 20.0}
    scenarios: *lab
evaluation:
  scenarios: [cybership-lab]
  episodes: 5
  baselines: [mbc, annc]
  max_steps: null
