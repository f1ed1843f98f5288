site_name: quadsim
site_description: A MuJoCo testbed for quadrotor planning and control
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
nav:
  - Home: index.md
  - Maps and worlds:
      - Maps: maps.md
      - Shapes and generated maps: shapes.md
  - Flying:
      - Command line: cli.md
      - Exit codes and failures: failures.md
      - Python API: python.md
  - Planning: planning.md
  - Controllers:
      - Your own controller: controllers.md
      - Built-in controllers: builtin-controllers.md
  - The lab's imperfections:
      - Profiles: profiles.md
      - The lab profile against the report: lab.md
      - Calibrate to your Crazyflie: calibrate.md
  - Many flights:
      - Sweeps: sweeps.md
      - Gymnasium environments: gym.md
      - Lab scripts and the live view: commander.md
  - Results:
      - Recording and replay: recording.md
      - Figures: figures.md
      - Benchmarks: benchmarks.md
  - Inside:
      - The simulation layer: simulation.md
      - "Contributing: tests and dependencies": contributing.md
      - Changelog: changelog.md
exclude_docs: |
  figures.py
validation:
  links:
    anchors: warn
    unrecognized_links: warn
