site_name: symmo
site_description: Symbolic Gauss-Newton motion optimization with CasADi
repo_name: symmo
docs_dir: docs
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
nav:
  - Getting started: index.md
  - Tutorials:
      - Writing a problem: tutorials/first-problem.md
      - Real robots and collision: tutorials/robots-and-collision.md
      - Compile once, solve many: tutorials/replanning.md
      - Motion generation on a scene: tutorials/planning.md
      - Sweeps on Dask: tutorials/sweeps.md
      - Gauss-Newton against exact: tutorials/diagnose.md
      - Exporting to a controller: tutorials/export.md
      - Adding a term or constraint family: tutorials/new-family.md
  - The paper's experiments: measurements/experiments/report.md
  - Reference:
      - The problem record: spec-schema.md
      - Problems and parameters: reference/problem.md
      - Terms: reference/terms.md
      - Constraints: reference/constraints.md
      - Robots and task maps: reference/model.md
      - The NLP and the result: reference/nlp.md
      - Solvers: reference/solvers.md
      - Scenes and planning: reference/planning.md
      - Evaluators and the build step: reference/evaluators.md
  - Measurements:
      - Benchmark: measurements/bench.md
      - Panda scene: measurements/bench-panda-scene.md
      - Panda shelf: measurements/bench-panda-shelf.md
      - Minimum torque: measurements/bench-reach-min-torque.md
      - Scenes (demo set): measurements/bench-scenes-demo.md
      - Scenes (generated): measurements/bench-scenes-generated.md
      - Sweeps: measurements/bench-sweep.md
