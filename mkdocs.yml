# The documentation site: `make docs` builds it into build/site (tests/test_docs_site.py builds it in strict mode).
site_name: odin-cosim
site_description: FMI co-simulation and verification toolkit for the ODIN underwater vehicle
docs_dir: docs
site_dir: build/site
theme:
  name: mkdocs
  navigation_depth: 3
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Using it:
      - The command line: commands.md
      - Scenarios: scenarios.md
      - STL requirements: stl.md
      - Navigation, estimator, drift: world.md
      - Perception, faults, delay: perception-and-faults.md
      - Reports: reports.md
      - The Python API: python-api.md
      - Results: results.md
  - Verifying:
      - Verifying a controller: verifying.md
      - What is checked: verification.md
      - Falsification: falsification.md
      - Campaigns: campaigns.md
      - Verdicts for CI: ci.md
  - Your controller and plant:
      - User controllers: user-controllers.md
  - FMUs and SSP:
      - The plant FMU: plant-fmu.md
      - Our controller elsewhere: exchange.md
      - The controller FMU: controller-fmu.md
  - Background:
      - The model: model.md
      - The published method: published-method.md
      - Benchmarks: benchmarks.md
      - Real-time iteration: real-time-iteration.md
      - The compiled solver and its cache: solver-cache.md
      - File formats: file-formats.md
      - Architecture: architecture.md
  - API reference:
      - Overview: api/index.md
      - Scenarios: api/scenario.md
      - One closed-loop run: api/cosim.md
      - Controllers: api/control.md
      - The world of a run: api/world.md
      - Reading and driving FMUs: api/fmu.md
      - Verification and campaigns: api/verify.md
      - Exchange: api/exchange.md
      - Reports: api/report.md
      - Errors, files, provenance, caches: api/base.md
