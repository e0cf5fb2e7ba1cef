site_name: facegeo
site_description: Riemannian shape analysis of 3D facial surfaces by level curves (Samir et al., IJCV 2009)
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_root_heading: true
            show_source: false
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: false
            filters: ["!^_"]

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - The method: method.md
  - What facegeo computes: pipeline.md
  - The fitted metric: fitted-metric.md
  - Workflow and config: workflow.md
  - Outputs: outputs.md
  - What facegeo refuses: refusals.md
  - Tests: testing.md
  - Benchmarks: benchmarks.md
  - Results: results.md
  - API reference:
      - api/index.md
      - api/core.md
      - api/geometry.md
      - api/mesh.md
      - api/io.md
      - api/curves.md
      - api/data.md
      - api/eval.md
      - api/workflow.md
      - api/viz.md
