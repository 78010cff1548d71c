site_name: hdtfusion
site_description: Fuse markerless and inertial motion capture with physiological sensors into a Human Digital Twin of a factory operator.
repo_url: ""
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  font: false  # the system's fonts: the site reads offline
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Guide:
      - Architecture: architecture.md
      - Conventions: conventions.md
      - Joints: joints.md
      - Messages: messages.md
      - Method: method.md
      - People in view: operators.md
      - Setting up a cell: setup.md
      - Ergonomics: ergonomics.md
      - Workcell: workcell.md
      - Physiology: physiology.md
      - Live sessions: live.md
      - ROS 2 without ROS: ros2.md
      - Sensors: sensors.md
      - Validation: validation.md
      - Performance: performance.md
  - Notebooks:
      - Drift analysis: notebooks/drift_analysis.ipynb
      - Well-being overview: notebooks/wellbeing_overview.ipynb
  - API reference:
      - hdtfusion: api/core.md
      - hdtfusion.physio: api/physio.md
      - hdtfusion.ergonomics: api/ergonomics.md
      - hdtfusion.workcell: api/workcell.md
      - hdtfusion.evaluation: api/evaluation.md
      - Engine modules: api/engine.md
      - Adapters: api/adapters.md
      - Application: api/app.md
plugins:
  - search
  - mkdocs-jupyter:
      execute: true
      include: ["notebooks/*.ipynb"]
  - mkdocstrings:
      handlers:
        python:
          paths: [src, .]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
hooks:
  - docs/hooks/mathml.py
