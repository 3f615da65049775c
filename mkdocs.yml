# The documentation site: `pip install -e ".[docs]" && mkdocs build --strict` (into site/), or
# `mkdocs serve`. Pages are docs/*.md; the notebooks, benchmarks/README.md and its figures join the
# site through site_tools/hooks.py, which also writes the CLI reference from `jifem COMMAND --help`.
site_name: jifem
site_description: Inverse-FEM shape sensing of beam and frame structures, and strain-sensor placement, in JAX
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

hooks:
  - site_tools/hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
            extensions:
              - site_tools/griffe_jifem.py:JifemDocstrings
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_if_no_docstring: false
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
            heading_level: 2
  # The notebooks are stored without outputs and take minutes to run: shown as they are (code and
  # text), not executed at build time (tests/test_notebooks.py executes them).
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: false
      include_source: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - iFEM and the inverse frame element: concepts/ifem.md
      - Placement criteria: concepts/placement-criteria.md
      - Errors of a reconstruction: concepts/uncertainty.md
      - Frames, joints and pieces: concepts/frames.md
      - The forward reference model: forward.md
      - Sensor kinds: sensor-kinds.md
      - Gratings that fail: faults.md
      - Shapes over time: records.md
      - Input checks: checks.md
  - How-to guides:
      - Monitor your own frame: howto/monitor.md
      - Choose gratings for your own frame: howto/choose-gratings.md
      - Error bars on a reconstruction: howto/error-bars.md
      - Compare layouts: howto/compare-layouts.md
      - Several processes or SLURM: cluster.md
      - Your own criterion in the search: howto/custom-criterion.md
  - Notebooks:
      - 01 Quickstart: notebooks/01_quickstart.ipynb
      - 02 The paper reproduced: notebooks/02_paper_reproduced.ipynb
      - 03 Placement study: notebooks/03_placement_study.ipynb
      - 04 Real-time monitoring: notebooks/04_realtime_monitoring.ipynb
  - Reference:
      - Command line: reference/cli.md
      - Model file and strain file: model-file.md
      - JSON outputs and units: reference/json.md
      - Conventions and equations: reference.md
      - Architecture: architecture.md
      - API:
          - Overview: reference/api/index.md
          - jifem (data types): reference/api/core.md
          - jifem.forward: reference/api/forward.md
          - jifem.inverse: reference/api/inverse.md
          - jifem.uncertainty: reference/api/uncertainty.md
          - jifem.placement: reference/api/placement.md
          - jifem.records: reference/api/records.md
          - jifem.optim: reference/api/optim.md
          - jifem.eig: reference/api/eig.md
          - jifem.io: reference/api/io.md
          - jifem.paper: reference/api/paper.md
          - jifem.studies: reference/api/studies.md
          - jifem.report and plotting: reference/api/report.md
  - The paper reproduced:
      - Overview: paper.md
      - Tables 2-4 in full, the wing's solves: inverse.md
      - Tables 5-9 in full: studies.md
  - Benchmarks:
      - Overview: measurements.md
      - Speed against other tools: benchmarks/README.md
      - Eigenvalue kernel: benchmarks/README_eig.md
      - Placement searches: placement.md
