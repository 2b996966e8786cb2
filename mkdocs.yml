# The documentation site: `make docs` (mkdocs build --strict; the `docs` extra), checked by tests/test_docs_site.py.
site_name: nms_gym
site_description: A neuro-musculoskeletal simulator of human rhythmic movement as Gymnasium environments
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Architecture: architecture.md
  - The seed paper's experiment: paper_experiment.md
  - Environments: environments.md
  - Basal ganglia and DBS: basal_ganglia_and_dbs.md
  - Basal-ganglia validation: bg/README.md
  - Walking: walking.md
  - Agents: agents.md
  - Ecosystem and speed: performance.md
  - Ecosystem clients: ecosystem.md
  - RLlib: rllib.md
  - Studies: studies.md
  - Testing: testing.md
  - API reference: api.md
hooks:
  - docs/_build/hooks.py
exclude_docs: |
  _build/
not_in_nav: |
  notes/**
  results/**
  results_v0/**
  walk/**
  walk_agents/**
  dbs_agents/**
  figures/**
validation:
  links:
    not_found: info          # the pages link to the repository's sources and data (../nms_gym/...), outside the site
    absolute_links: info
    unrecognized_links: info
    anchors: info
markdown_extensions:
  - tables
  - admonition
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
