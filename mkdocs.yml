site_name: auvoa
site_description: Dynamic obstacle avoidance for AUVs — the SCD-SAPF method, baselines, optimisers and studies
# Generated tables are included into pages by pymdownx.snippets, not built on their own.
exclude_docs: |
  generated/
theme:
  name: material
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
extra_javascript:
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Scenario files: scenarios.md
  - Metrics: metrics.md
  - Vehicle model: vehicle.md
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
      - Readings of the paper: reproduction/readings.md
  - Performance: performance.md
