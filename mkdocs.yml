# The documentation site: the pages of docs/ and an API reference generated from the docstrings.
#   .venv/bin/mkdocs build --strict      (scripts/test runs it; the site goes to site/, ignored by git)
#   .venv/bin/mkdocs serve               (http://127.0.0.1:8000)
site_name: avservo
site_description: Adaptive uncalibrated visual servoing of robot manipulators without measuring the image velocity
docs_dir: docs
site_dir: site
use_directory_urls: false

theme:
  name: material
  # system fonts: the site loads nothing from the network (Material would fetch its fonts; MathJax is shipped)
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Examples and tutorial: examples.md
  - Guides:
      - Python API (contract): api.md
      - Deploying the controller (C API, ros2_control): deploy.md
      - Architecture and the sampling model: architecture.md
      - The paper's scheme on a real camera: real-camera.md
      - Baselines and robust modifications: baselines.md
      - Designing for a camera: design.md
      - avservo compare: compare.md
      - The comparison report: compare-output/report.md
      - Modelling choices: choices.md
      - Security and faults: security.md
      - Notation: notation.md
      - avservo reproduce: reproduction.md
      - The reproduction report: reproduction-output/report.md
      - How the reports reason: how-reports-reason.md
  - API reference:
      - reference/index.md
      - Running a loop: reference/api.md
      - Configs: reference/config.md
      - Controller: reference/controller.md
      - Your own plant: reference/plant.md
      - Theory helpers: reference/theory.md
      - Design: reference/design.md
      - Sweeps: reference/study.md
      - Animation: reference/animate.md
      - MuJoCo: reference/mujoco.md
      - Metrics: reference/metrics.md
      - Atomic writes: reference/atomic.md

exclude_docs: |
  reproduction-output/maps/
  reproduction-output/signals.*
  reproduction-output/report.html
  compare-output/report.html

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  # equations: $...$ and $$...$$ (\tag{n}: the paper's number), typeset by MathJax shipped with the site
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

# the config and signal tables, and MathJax copied from its package into the site (scripts/mkdocs_hooks.py)
hooks:
  - scripts/mkdocs_hooks.py

extra_javascript:
  - javascripts/mathjax-config.js
  - assets/mathjax/tex-svg.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [python]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: true
            heading_level: 2
