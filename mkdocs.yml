# The documentation site: `make docs` builds it into site/ (tests/test_docs.py builds it too,
# and runs every command and example the pages show).
site_name: kanoa
site_description: Formal task allocation and scheduling for heterogeneous multi-robot missions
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
  - admonition
  - pymdownx.highlight
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
nav:
  - Overview: index.md
  - Commands: commands.md
  - Problem language: language.md
  - Scheduling semantics: semantics.md
  - Search strategies and bounds: strategies.md
  - Sweeps: sweeps.md
  - Recordings: recordings.md
  - Report, replay, nightly: reading.md
  - Architecture: architecture.md
  - Performance: performance.md
  - Testing: testing.md
