# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` (or `mkdocs build --strict`).
site_name: pantogym
site_description: A validated pantograph-catenary simulator and Gymnasium environments for active pantograph control
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - The model: model.md
  - Validation: validation.md
  - Environments: environments.md
  - The realistic world: world.md
  - Controllers and comparison: controllers.md
  - Reinforcement learning: rl.md
  - The benchmark: benchmark.md
  - Parameter sweeps: sweeps.md
  - Drop tests and waves: waves.md
  - Neighbouring tracks: tracks.md
  - Penalty and constraint contact: contact.md
  - Beyond one machine (Ray): scaling.md
  - Performance: performance.md
  - Configs: configs.md
  - API reference: api.md
  - Changelog: changelog.md

# docs/results and docs/policies link to agents/results and the shipped policies (their figures);
# the policies' weights are not part of the site
exclude_docs: |
  *.zip
  *.pkl
  *.csv
  *.json

not_in_nav: |
  results/**

validation:  # with strict: true, a broken link or anchor fails the build
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:  # docs/changelog.md includes the top-level CHANGELOG.md
      base_path: [.]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
