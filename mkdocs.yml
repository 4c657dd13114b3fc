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
  outputs.py
  hooks/
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
  - admonition
  - def_list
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
  - Install: install.md
  - Tutorial:
      - Getting started: getting-started.md
  - How-to guides:
      - Your own recordings: howto/own-data.md
      - Your own motion capture (BVH, MVNX): howto/bvh.md
      - AMASS on SMPL bodies: howto/amass.md
      - DIP-IMU and TotalCapture: howto/real-imu.md
      - Where sensors may go: howto/constraints-zones.md
      - Real sensors, robustly: howto/real-sensors.md
      - Verify a placement: howto/verify.md
      - Choose how many sensors: howto/choose-k.md
      - Run a benchmark: howto/benchmarks.md
      - Train and export the pose model: howto/deploy.md
      - Run it on a cluster: howto/cluster.md
      - Run on a GPU: gpu.md
      - Write a strategy plug-in: howto/strategy-plugin.md
      - Add an executor, export format or objective: howto/other-plugins.md
  - Reference:
      - Run files: run-files.md
      - Benchmark files: benchmark-files.md
      - Command line: cli.md
      - Python API: api.md
      - Data formats and loaders: data.md
      - Surface sites and zones: surface.md
      - Sensor error models: sensors.md
      - Verification: verification.md
      - Strategies: strategies.md
      - Metrics: metrics.md
      - The built-in synthetic data: synthetic.md
      - Reproducibility and near-ties: reproducibility.md
      - Performance: performance.md
      - Domain facts and sources: reference.md
      - Troubleshooting and questions: troubleshooting.md
      - Glossary: glossary.md
  - Explanation:
      - Benchmark results: results.md
      - Sim-to-real: sim-to-real.md
      - Reading a report: reading-the-report.md
      - Scorer fidelity: scorer-fidelity.md
  - Developers:
      - Concepts and layers: concepts.md
      - "Internals: costs and workarounds": internals.md
