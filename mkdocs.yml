site_name: rotoropt
site_description: Modelling, analysis and control of multicopter drones on one symbolic CasADi model
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.suggest

# The build must not depend on what studies and benchmarks leave next to their pages.
exclude_docs: |
  _mkdocs/
  *.json

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn

# A list may follow a paragraph line directly and nest by two spaces, as on GitHub, where
# the same pages are read.
hooks:
  - docs/_mkdocs/markdown_lists.py

markdown_extensions:
  - mdx_truly_sane_lists:
      nested_indent: 2
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

extra_css:
  - stylesheets/extra.css

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  # Link tooltips would show where an object is defined (a private module); no tooltips.
  - autorefs:
      link_titles: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            # Only the public API: what each public module exports (docs/_mkdocs/public_api.py),
            # never a private module or an underscore name.
            extensions:
              - docs/_mkdocs/public_api.py:PublicApi
            filters: public
            show_submodules: false
            show_root_heading: false
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            merge_init_into_class: true
            docstring_section_style: table
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - How-to guides:
      - Describe a vehicle: vehicle-files.md
      - Trim, linearise, analyse: trim-and-linearisation.md
      - References and disturbances: references-and-disturbances.md
      - Fly with an MPC: how-to/fly-with-mpc.md
      - Tune the PID: how-to/tune-the-pid.md
      - Write your own controller: how-to/own-controller.md
      - Fly many flights at once: how-to/batch-flights.md
      - Monte-Carlo sweeps: sweeps.md
      - Identify a vehicle from flight logs: identification.md
      - Export C code: c-export.md
  - Reference:
      - reference/index.md
      - rotoropt: reference/rotoropt.md
      - rotoropt.errors: reference/errors.md
      - rotoropt.codegen: reference/codegen.md
      - rotoropt.files: reference/files.md
      - rotoropt.physics: reference/physics.md
      - rotoropt.vehicle: reference/vehicle.md
      - rotoropt.model: reference/model.md
      - rotoropt.analysis: reference/analysis.md
      - rotoropt.references: reference/references.md
      - rotoropt.disturbances: reference/disturbances.md
      - rotoropt.pid: reference/pid.md
      - rotoropt.mpc: reference/mpc.md
      - rotoropt.sim: reference/sim.md
      - rotoropt.tuning: reference/tuning.md
      - rotoropt.identification: reference/identification.md
      - rotoropt.export: reference/export.md
      - rotoropt.plotting: reference/plotting.md
  - Explanation:
      - Architecture: architecture.md
      - The model: model.md
      - Conventions: conventions.md
      - Errata of the seed article: errata.md
      - The closed loop and the PID: closed-loop.md
      - Model predictive control: mpc.md
      - PID tuning: tuning.md
      - Development notes: development.md
  - Studies:
      - Trim and modes: trim_and_modes.md
      - PID tuning before and after: tune_pid.md
      - PID against MPC: comparison.md
  - Benchmarks:
      - Speed: benchmarks.md
      - Agreement with the peers: peers.md
