site_name: usv-gym
site_description: A Gymnasium environment for prescribed-performance tracking control of an underactuated marine vessel
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - The environment: environment.md
  - A scenario of your own: new-scenario.md
  - The paper's controllers: controllers.md
  - The paper's equations: paper-notes.md
  - The MPC and feasibility: mpc.md
  - Agents and training: agents.md
  - Leaderboards: leaderboard.md
  - Performance: performance.md
  - Reliability and security: reliability.md
  - Architecture: ARCHITECTURE.md
  - API reference:
      - usv_gym: api/usv_gym.md
      - baselines: api/baselines.md
      - agents: api/agents.md
  - Notebook:
      - 2026-12-22, learned policies: notebook/2026-12-22-learned-policies.md
      - 2026-12-22, the safety filter: notebook/2026-12-22-safety-filter.md
      - 2026-12-22, a QP solver for the real-time iteration: notebook/2026-12-22-rti-qp-solver.md
      - 2026-12-22, the filter's terminal margin: notebook/2026-12-22-filter-terminal-margin.md
      - 2026-12-25, the filter on paper-4x: notebook/2026-12-25-filter-paper-4x.md
