site_name: handqp
site_description: Quadratic-program control of multi-finger robot hands
repo_name: handqp
docs_dir: docs
strict: true

theme:
  name: material
  # the site ships its own fonts (the system's): no request leaves the page
  font: false
  features:
    - content.code.copy
    - navigation.sections

nav:
  - Home: index.md
  - Install and quick start: install.md
  - Concepts: concepts.md
  - Guides:
      - Bring your own hand: guides/custom_hand.md
      - Write a task or a constraint: guides/custom_task.md
      - Why the QP's defaults: guides/qp_defaults.md
      - The whole-hand QP: guides/wholehand.md
      - Drive another simulator or a robot: guides/other_simulator.md
      - Tune the gains: guides/tuning.md
      - Render, view and plot: guides/render.md
      - Run a 1 000-seed sweep on Ray: guides/ray_sweep.md
      - The task as a Gymnasium environment: guides/gym.md
  - The official world: official_world.md
  - Robustness: robustness.md
  - Benchmark results: benchmarks.md
  - API reference:
      - handqp: reference/handqp.md
      - handqp.control: reference/control.md
      - handqp.estimation: reference/estimation.md
      - handqp.tasks: reference/tasks.md
      - handqp.constraints: reference/constraints.md
      - handqp.solvers: reference/solvers.md
      - handqp.sim: reference/sim.md
      - handqp.envs: reference/envs.md
      - handqp.rrc: reference/rrc.md
      - handqp.bench and handqp.plots: reference/bench.md
  - Changelog: changelog.md

hooks:
  - docs/math_hook.py

markdown_extensions:
  - admonition
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [".", "docs/examples"]
      check_paths: true


plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            # the docstrings' reST math (:math:, .. math::) as the site's math
            extensions: [docs/rest_math.py]
            docstring_style: google
            # "q_min, q_max: ..." documents two parameters in one entry; griffe's
            # Google parser reads it as one unknown name, so do not warn on it.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: true
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
