# The documentation site: `mkdocs build --strict` (the dev extra installs it); `mkdocs serve` to read it.
# The env pages (docs/envs) are made from the envs' docstrings by `assistive-marl docs`; the API pages
# (docs/api) by mkdocstrings from the code's docstrings at build time.
site_name: assistive-marl
site_description: Assistive human-robot tasks on PyBullet as PettingZoo environments, synthetic human populations, and the paper's PALM robot with its baselines.
docs_dir: docs
site_dir: site
# The link to the source in the header: the project has no public address yet, so the one hosting the
# site names it (`ASSISTIVE_MARL_REPO_URL=https://... mkdocs build`); unset, the header has no link.
repo_url: !ENV [ASSISTIVE_MARL_REPO_URL, null]
edit_uri: ""
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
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
            docstring_style: sphinx
            extensions:
              - tools/docs_griffe.py:SphinxRolesAsCode
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            line_length: 88  # black (the dev extra) wraps long signatures
            show_labels: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Environments:
      - AssistiveReacher-v0: envs/AssistiveReacher-v0.md
      - AssistiveReacher-v1: envs/AssistiveReacher-v1.md
      - ItchScratching-v0: envs/ItchScratching-v0.md
      - BedBathing-v0: envs/BedBathing-v0.md
      - Speed and memory: performance.md
  - Guides:
      - Using it: usage.md
      - Architecture: architecture.md
      - Populations: populations.md
      - Learners: learners.md
      - Other trainers and play: trainers.md
      - Reproduction: reproduction.md
      - "Protocol: intervals, replicates, held-out people": protocol.md
      - Reliability: reliability.md
  - Results:
      - The paper's claims: paper-claims.md
      - The quick preset: results.md
      - The standard preset: results-standard.md
      - Online adaptation: online-adaptation.md
      - New people:
          - The verdict and the plan: new-people.md
          - "Candidates 1-5: the task and more partners": new-people-task-and-partners.md
          - "Candidates 6-7: the gates and RMA's readers": new-people-gates-and-rma.md
          - "Candidates 8-11: where RMA's readers lose": new-people-rma-readers.md
          - "Candidates 12 on: the gates' members": new-people-gate-windows.md
          - "New people as new conventions": new-people-conventions.md
          - "Candidate 16: the policy that transfers": new-people-transfer.md
          - "Candidate 17: the threshold from training data": new-people-threshold.md
          - "Reading goals from motion; candidate 18": new-people-motion.md
          - "Reading the task from the reward; candidates 19-23": new-people-reward.md
          - "The reward reader's training people; candidates 24-27": new-people-partners.md
      - Records (dated tables):
          - "Protocol, itch D2: 10 replicates": data/protocol-itch-d2.md
          - "Protocol, reacher-far: 10 replicates": data/protocol-reacher-far.md
          - "Protocol, bathing: 10 replicates": data/protocol-bathing.md
          - "New-people screens, itch D2": data/new-people-screen.md
          - Tables re-read with t intervals: data/reread.md
          - Standard preset tables (t intervals): data/standard-results.md
          - Quick preset intervals: data/quick-results-intervals.md
          - Paper-core tables so far: data/paper-core-results-partial.md
          - Paper-core reacher MLP (AMD): data/paper-core-reacher-mlp.md
          - Paper-core reacher on AMD: data/paper-core-reacher-amd.md
          - Latent-size tables: data/latent-size-results.md
          - Standard preset, first runs (Intel): data/standard-2026-12-14-intel.md
  - API reference:
      - assistive_marl: api/assistive_marl.md
      - assistive_marl.vector: api/vector.md
      - populations: api/populations.md
      - learners.api: api/learners.api.md
      - "learners: configs": api/learners.configs.md
      - learners.adapters: api/learners.adapters.md
      - learners.evaluation: api/learners.evaluation.md
      - learners.rl.knobs: api/learners.rl.knobs.md
      - experiments: api/experiments.md
