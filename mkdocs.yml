site_name: mrac_analysis
site_description: MRAC of nonlinear plants linear in their unknown parameters — structure, certificates, simulation, reports.
repo_name: mrac_analysis
strict: true
theme:
  name: material
  features:
    - content.code.copy
nav:
  - Home: index.md
  - Scenarios and structure analysis: scenarios.md
  - Direct MRAC examples: examples.md
  - Certificates: certificates.md
  - Adaptive laws: laws.md
  - The lesson report: report.md
  - The lesson as a notebook: lesson.ipynb
  - Performance: performance.md
  - Large sweeps and clusters: distributed.md
  - C code of the sampled controller: codegen.md
  - Command line: cli.md
  - Limits and guarantees: limits.md
  - Architecture: architecture.md
  - API reference: api.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  # Renders docs/lesson.ipynb, executed at build time (a failing cell fails the build), so the
  # page shows this version's numbers and figures; the notebook is stored without outputs.
  - mkdocs-jupyter:
      include: ["lesson.ipynb"]
      execute: true
      allow_errors: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            members_order: source
validation:
  links:
    not_found: warn
    anchors: warn
