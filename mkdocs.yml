# The docs site: the hand-written guides of docs/ and an API reference generated from the docstrings
# (mkdocstrings, static analysis: building imports nothing of evacgym). CI: mkdocs build --strict.
site_name: evacgym
site_description: Reinforcement learning and optimisation for building evacuations on a fast Social Force Model
docs_dir: docs
site_dir: site
strict: true
theme:
  name: mkdocs
# Study data and generated reports (their text is not written for MkDocs).
exclude_docs: |
  fidelity/landscape/
nav:
  - Home: index.md
  - Guides:
      - Gymnasium environments: envs.md
      - PettingZoo pedestrians: pedestrians.md
      - Training on many seeds: training.md
      - RLlib: rllib.md
      - Scene families: families.md
      - Floor plans from files: plans.md
      - Viewing in a browser: view.md
      - Physics: physics.md
      - Fidelity: fidelity.md
      - Performance: performance.md
      - Benchmark: benchmark.md
      - Comparison of searchers and controllers: compare.md
      - Contextual design policy: contextual.md
      - Contextual design of unseen buildings: benchmark_contexts.md
      - Reproducing the paper: reproduce.md
  - Study outputs:
      - Paper reproduction report: report/REPORT.md
      - Design benchmark: benchmark/design.md
      - Door benchmark (one door): benchmark/doors-one-door.md
      - Door benchmark (two doors): benchmark/doors-two-door.md
      - Calibration: fidelity/calibration.md
      - Calibration (refined): fidelity/refine/calibration.md
  - API reference:
      - evacgym.sfm: api/sfm.md
      - evacgym.runs: api/runs.md
      - evacgym.envs: api/envs.md
      - evacgym.agents: api/agents.md
      - evacgym.training: api/training.md
      - evacgym.studies: api/studies.md
# Broken links and anchors between the pages fail the strict build; pages outside the nav (new study
# outputs) are only reported.
validation:
  omitted_files: info
  absolute_links: info
  unrecognized_links: warn
  anchors: warn
  links:
    not_found: warn
markdown_extensions:
  - toc:
      permalink: true
  - admonition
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
              # Our docstrings use "Args:" / "Returns:" in places and free prose elsewhere.
              warn_unknown_params: false
              # "d, w: ..." documents two parameters on one line (griffe reads it as one untyped name);
              # the types are in the signatures, which the pages show.
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_object_full_path: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 3
            merge_init_into_class: true
