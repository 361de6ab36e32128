site_name: auvoa
site_description: Dynamic obstacle avoidance for AUVs — the SCD-SAPF method, baselines, optimisers and studies
# Generated tables are included into pages by pymdownx.snippets, not built on their own.
exclude_docs: |
  generated/
theme:
  name: material
  # System fonts: the pages load nothing from the network (no Google Fonts).
  font: false
  features:
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true
# Maths offline: a pinned KaTeX from the npm registry, fetched and checked at build time by
# tools/mkdocs_katex.py (nothing from a CDN, nothing large committed).
hooks:
  - tools/mkdocs_katex.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            show_signature_annotations: true
            separate_signature: true
extra_javascript:
  - assets/katex/katex.min.js
  - assets/katex/contrib/auto-render.min.js
  - javascripts/katex-init.js
extra_css:
  - assets/katex/katex.min.css
  - stylesheets/extra.css
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Scenario files: scenarios.md
  - Metrics: metrics.md
  - Vehicle model: vehicle.md
  - Robustness to model mismatch: robustness.md
  - TAPF baseline: tapf.md
  - Tracking: tracking.md
  - SCD-SAPF: scd-sapf.md
  - Solvers: solvers.md
  - Optimisers compared: optimisers.md
  - Planners compared: planners.md
  - Studies: studies.md
  - Tuning: tuning.md
  - Running on a cluster: cluster.md
  - Reproduction:
      - reproduction/index.md
      - Section 4.1: reproduction/section-4-1.md
      - Section 4.2: reproduction/section-4-2.md
      - Section 4.3: reproduction/section-4-3.md
      - Parameter sets: reproduction/parameters.md
      - Claims and verdicts: reproduction/claims.md
      - Verdict rules: reproduction/rules.md
      - Readings of the paper: reproduction/readings.md
  - Performance: performance.md
  - API reference: api.md
