# The documentation site: `mkdocs build --strict` (or `make docs`) writes it to build/site,
# `mkdocs serve` shows it while you edit. The CLI reference page (cli.md) is generated at
# build time from flighttest.cli.build_parser() by the hook docs/gen_cli.py.
site_name: Occlusion-aware coverage flight-test harness
site_description: Plan occlusion-aware coverage missions, fly them on SITL through MAVSDK, record to MCAP and review the flights.
docs_dir: docs
site_dir: build/site
use_directory_urls: false

theme:
  name: readthedocs

hooks:
  - docs/gen_cli.py

exclude_docs: |
  *.py
  __pycache__/

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - toc:
      permalink: true

nav:
  - Home: index.md
  - Using flighttest:
      - Commands in detail: commands.md
      - CLI reference: cli.md
      - Scenarios and campaigns: scenarios.md
      - Operations: operations.md
      - Watching live: live.md
      - Reliability and exit codes: reliability.md
  - Planner:
      - Pipeline and performance: planner.md
      - "Optimal: fewest viewpoints": optimal.md
      - "GNN viewpoints (Appendix A)": gnn.md
      - Visibility rules: visibility.md
      - Clearance: clearance.md
      - Camera actions: camera.md
      - LiDAR maps: lidar.md
  - Flying:
      - SITL backends: sitl-backends.md
      - Flight model: flight-model.md
      - Autopilot parameters: parameters.md
      - Fidelity: fidelity.md
  - File formats:
      - Map file: map-format.md
      - Flight recording (MCAP): mcap-format.md
      - Autopilot logs: flight-logs.md
  - Architecture: architecture.md
  - Benchmarks and tests: benchmarks.md
