site_name: auvoa
site_description: Dynamic obstacle avoidance for AUVs — the SCD-SAPF method, baselines, optimisers and studies
# Generated tables are included into pages by pymdownx.snippets, not built on their own.
exclude_docs: |
  generated/
# --strict fails on a link to a missing page or anchor, not only on a missing page.
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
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
      # Headings keep their letters in their anchors (the fuzzy λ: #the-fuzzy-λ-...).
      slugify: !!python/object/apply:pymdownx.slugs.slugify
        kwds:
          case: lower
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true
# Maths offline: a pinned KaTeX from the npm registry, fetched and checked at build time by
# tools/mkdocs_katex.py (nothing from a CDN, nothing large committed).
hooks:
  - tools/mkdocs_katex.py
  # Every public module in the API reference (tools/mkdocs_api.py).
  - tools/mkdocs_api.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            # The docstrings' Sphinx roles as cross-references (tools/griffe_sphinx_roles.py).
            extensions:
              - tools/griffe_sphinx_roles.py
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
  - Examples: examples.md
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
  - Gymnasium environment: gym.md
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
  - API reference:
      - api.md
      - toolkit: api/toolkit.md
      - solvers: api/solvers.md
      - studies: api/studies.md
