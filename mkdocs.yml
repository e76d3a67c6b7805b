site_name: sensor-swarm
site_description: Distributed consensus simulator for the optimal placement of range-only mobile sensors
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_if_no_docstring: false
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Reference:
      - Scenario reference: scenarios.md
      - Results reference: results.md
      - Command line: cli.md
      - Python API and pytest plugin: python-api.md
  - Chapters:
      - Engines: engines.md
      - Estimators: estimators.md
      - Faults: faults.md
      - Target tracking: tracking.md
      - Transport and wire format: transport.md
      - Seeing a run: view.md
      - Benchmarks: benchmarks.md
      - Benchmark method: repo/benchmarks/README.md
      - Studies: studies.md
      - Architecture and development: architecture.md
  - API reference: api-reference.md
