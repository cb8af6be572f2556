site_name: plateflow
site_description: Block-diagram dataflow for real-time robot control, and a ball-on-plate balancer on a UR7e

docs_dir: docs
strict: true
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy]
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your first graph: first-graph.md
  - Guides:
      - Simulation and scenarios: guides/simulation.md
      - Loop analysis: guides/analysis.md
      - Studies and tuning: guides/studies.md
      - Identification from a recording: guides/identification.md
      - Recordings, replay and Foxglove: guides/recordings.md
      - The robot and its safety: guides/robot.md
      - The controller graph and the Python API: guides/controller.md
      - Writing blocks and plugins: guides/blocks.md
      - Graph files and their limits: guides/graph-files.md
      - Benchmarks: guides/benchmarks.md
  - The pipeline: pipeline.md
  - Reference:
      - Block types: reference/blocks.md
      - Python API: reference/api.md
      - Command line: reference/cli.md
  - The repository's layout: layout.md
  - Changes: changelog.md
