# The project's documentation site: `mkdocs build --strict` (the `docs` extra), checked by .ci/run.
site_name: Force-deviation harness
site_description: MuJoCo validation harness for predicted static pose deviations of torque-controlled robots under external forces
docs_dir: docs
site_dir: site
exclude_docs: |
  _hooks/
hooks:
  - docs/_hooks/sphinx_roles.py
theme:
  name: readthedocs
  navigation_depth: 3
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              # Numba kernels take untyped arguments, and some docstrings document two
              # arguments on one line ("qpos, qvel: ..."): neither is an error here.
              warn_missing_types: false
              warn_unknown_params: false
            show_submodules: true
            show_source: false
            members_order: source
            show_root_heading: true
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: false
nav:
  - Home: index.md
  - Using the harness:
      - Running campaigns: campaigns.md
      - Scenario files: scenarios.md
      - Output files: outputs.md
      - On a cluster: cluster.md
      - What is simulated: simulation.md
      - Other robots: robots.md
      - Validate your own controller: validate-your-controller.md
      - Validate a recording from your robot: recordings.md
      - Rendering: rendering.md
      - Bad input and numerics: robustness.md
      - Development: development.md
  - The paper's experiments:
      - Results on the default campaign: results.md
      - Exact a-priori prediction: exact-prediction.md
      - Joints at their limits: joint-limits.md
      - Deviation polytopes: polytopes.md
      - Two arms carrying one load: two-arms.md
      - N arms carrying one load: n-arms.md
      - The real robot is not the model: plant.md
      - Table I under an imperfect plant: table1.md
      - Sensitivity to each imperfection: sensitivity.md
  - Performance:
      - Measured costs: costs.md
      - A campaign against the simulator's floor: performance.md
      - Benchmarks: benchmarks.md
  - API reference:
      - Controllers: reference/controllers.md
      - Robot: reference/robot.md
      - Scenarios: reference/scenario.md
      - Simulation: reference/simulation.md
      - Predictions: reference/prediction.md
      - Campaigns: reference/campaign.md
      - Analysis: reference/analysis.md
      - Recordings: reference/recording.md
      - Experiment kinds: reference/kinds.md
      - Rendering: reference/render.md
      - Command lines and errors: reference/cli.md
  - Changelog: changelog.md
