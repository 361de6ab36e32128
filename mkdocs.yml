site_name: auvoa
site_description: Dynamic obstacle avoidance for AUVs — the SCD-SAPF method, baselines, optimisers and studies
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
