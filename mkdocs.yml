site_name: fatigue-posture
site_description: The posture to hold a box for as long as possible, and how long that is
repo_url: https://github.com/fatigue-posture/fatigue-posture
edit_uri: ""
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  _hooks/
  _snippets/
hooks:
  - docs/_hooks/generate.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
      auto_append: ["docs/_snippets/abbreviations.md"]
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options:
              returns_named_value: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            separate_signature: true
            show_signature_annotations: true
            merge_init_into_class: true
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Holding a box: guide/hold.md
      - Maximum load: guide/max-load.md
      - Work–rest schedules: guide/work-rest.md
      - Switching strategies: guide/switching.md
      - Repetitive lifting: guide/lifting.md
      - Studies and experiment files: guide/experiments.md
      - The app: guide/app.md
      - Bring your own URDF: guide/urdf.md
  - Model:
      - The model: model.md
      - Model assumptions: assumptions.md
  - Reproducing the paper:
      - Reproducing the paper: reproducing.md
      - The script's output: reproduction.md
  - Validation: validation.md
  - Reliability: reliability.md
  - Performance: performance.md
  - Reference:
      - Command line: reference/cli.md
      - Experiment file keys: reference/experiment-keys.md
      - Python API: reference/api.md
      - Glossary: glossary.md
  - Development: development.md
  - Changelog: changelog.md
