site_name: imuoptimize
site_description: Data-driven placement of inertial sensors (IMUs) on the human body
docs_dir: docs
strict: true
use_directory_urls: false
theme:
  name: mkdocs
  navigation_depth: 3
  # highlight.js comes from a CDN, which an offline machine cannot reach
  highlightjs: false
not_in_nav: |
  results/*
exclude_docs: |
  generate.py
  hooks/
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
  - admonition
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            heading_level: 3
            merge_init_into_class: true
            show_signature_annotations: false
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Tutorial:
      - Getting started: getting-started.md
  - How-to guides:
      - Your own data, AMASS, DIP-IMU, TotalCapture: data.md
      - Constraints, surface pools and zones: surface.md
      - Real sensors and robust objectives: sensors.md
      - Verify a placement: verification.md
      - Run a benchmark: results.md
      - Write a strategy plug-in: howto/strategy-plugin.md
  - Reference:
      - Run files: run-files.md
      - Command line: cli.md
      - Python API: api.md
      - Strategies: strategies.md
      - Metrics: metrics.md
      - The built-in synthetic data: synthetic.md
      - Performance: performance.md
      - Domain facts and sources: reference.md
  - Explanation:
      - Concepts and layers: concepts.md
      - Sim-to-real: sim-to-real.md
      - Reading a report: reading-the-report.md
      - "Internals: costs and workarounds": internals.md
