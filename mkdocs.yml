# The docs site: the Markdown pages of docs/ and an API reference built from the docstrings
# (mkdocstrings-python, Google style). ./dev.sh docs builds it strictly into site/ (git-ignored);
# .ci/run does the same after the tests.
site_name: haptic_gym
site_description: An open benchmark for haptic stabilizers (Time Domain Passivity controllers)
docs_dir: docs
site_dir: site
theme:
  name: mkdocs
exclude_docs: |
  reference/
  figures/*.json

nav:
  - Home: index.md
  - Results: results.md
  - Controllers: controllers.md
  - Environment: env.md
  - Leaderboard: leaderboard.md
  - Metrics: metrics.md
  - Learned operators: agents.md
  - Z-width: zwidth.md
  - Hardening: hardening.md
  - Teleoperation: teleop.md
  - Architecture: architecture.md
  # The API pages: one per public package, each a few `::: module` lines. A module that moves
  # changes its page's lines only; the run harness and the studies (leaderboard/pool.py,
  # ray_backend.py, store.py, versions.py, episode.py, convergence.py, analytic.py, zwidth/)
  # are left out while they move, and so are haptic_gym.loop and passivity/kernels.py.
  - API reference:
      - api/index.md
      - haptic_gym.passivity: api/passivity.md
      - haptic_gym.wrappers: api/wrappers.md
      - haptic_gym.envs: api/envs.md
      - haptic_gym.metrics: api/metrics.md
      - haptic_gym.operators: api/operators.md
      - haptic_gym.leaderboard: api/leaderboard.md
      - haptic_gym.studies.stress: api/stress.md

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
