site_name: ipsac
site_description: UAV trajectory and beamforming optimization for integrated periodic sensing and communication
repo_name: ipsac
docs_dir: docs
exclude_docs: |
  hooks/
strict: true
validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - docs/hooks/benchmarks.py

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [docs]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - The letter: tutorials/letter.md
      - The network: tutorials/network.md
      - A Monte Carlo: tutorials/monte-carlo.md
      - A cluster sweep: tutorials/cluster.md
      - Bring your own trajectory or algorithm: tutorials/bring-your-own.md
  - Theory:
      - The letter's model: theory/letter.md
      - Proposition 1: theory/beamforming.md
      - The letter's schemes: theory/letter-schemes.md
      - The letter's certificate: theory/letter-certificate.md
      - The network model: theory/network.md
      - The network's schemes: theory/network-schemes.md
      - Algorithm 1 (penalty-sca): theory/penalty-sca.md
      - The network's certificate: theory/network-certificate.md
      - Design notes: theory/design.md
      - The sweep engine: engine.md
      - Bad input and reliability: bad-input.md
  - Reproducing the papers:
      - The letter's figures and claims: reproducing/letter.md
      - The journal's figures and claims: reproducing/network.md
      - The journal's figures, decisions and timings: figures/network/README.md
  - Benchmarks: benchmarks.md
  - API reference:
      - ipsac (the letter): api/letter.md
      - ipsac.network: api/network.md
      - ipsac.sweep: api/sweep.md
      - ipsac.core.errors: api/errors.md
      - Result classes: api/results.md
