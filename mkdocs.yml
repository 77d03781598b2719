# The documentation site: `mkdocs build --strict` (CI runs it; a broken link, anchor or
# API reference fails the build). `mkdocs serve` previews it. Output: site/ (git-ignored).
site_name: pam-gym
site_description: >-
  A Gymnasium benchmark for controlling pneumatic artificial muscles: the simulated rig,
  the paper's PI sliding-mode controller, classical and RL baselines, and the scoring.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

# Not pages: the griffe extension that finds the package-dir subpackages, and the
# robustness studies' append-only case logs (git-ignored).
exclude_docs: |
  _griffe/
  **/cases.jsonl

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences

# MathJax renders the equations (pymdownx.arithmatex); loaded by the reader's browser.
extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            # controllers/, baselines/ and eval/ install as pam_gym.controllers,
            # pam_gym.baselines and pam_gym.eval (setuptools package-dir); griffe would
            # look for them under pam_gym/. This extension reads the mapping from
            # pyproject.toml and attaches them (static analysis, nothing is imported).
            extensions:
              - docs/_griffe/package_dir.py:PackageDir
            docstring_style: sphinx
            # The controllers take their gains as keyword overrides (**overrides) and
            # document each gain as a :param:; griffe would warn that the signature
            # has no such parameter.
            docstring_options:
              warnings: false
            show_submodules: true
            members_order: source
            show_source: false
            heading_level: 2
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false

nav:
  - Home: index.md
  - The model: model.md
  - "Calibration (pam-calibrate)": calibration.md
  - "PAM-Track-v0": env.md
  - "The antagonistic joint":
      - "The plant and the env": joint.md
      - "Evaluating on the joint": joint_evaluation.md
      - "RL on the joint": rl_joint.md
  - Controllers: controllers.md
  - "Evaluation (pam-eval)": evaluation.md
  - Robustness: robustness.md
  - "Tuning (pam-tune)": tuning.md
  - "RL (pam-train)": rl.md
  - "RL on the rig tier": rl_rig.md
  - "Residual RL on PISMC": rl_residual.md
  - "Time to PISMC's figure": time_to_target.md
  - "Speed (pam-bench)": speed.md
  - Layout: layout.md
  - Generated reports:
      - "pam-eval: seven controllers": results/report.md
      - "pam-eval: over training seeds": results/aggregate.md
      - "PPO, SAC and TD3, five seeds each": rl_seeds/report.md
      - "PPO, SAC and TD3: over training seeds": rl_seeds/aggregate.md
      - "pismc+ppo, five seeds": rl_residual/report.md
      - "pismc+ppo, five seeds: over training seeds": rl_residual/aggregate.md
      - "Robustness: 200 plants": robustness/report.md
      - "Sweep: viscous damping": sweep_damping/report.md
      - "Calibration: the rig tier": calibration/rig/residuals.md
      - "The verdict: two tiers": verdict/verdict.md
      - "Robustness, rig tier: as shipped": robustness_rig_shipped/report.md
      - "Robustness, rig tier: tuned": robustness_rig/report.md
      - "Robustness, rig tier: the agents": robustness_rig_agents/report.md
      - "Robustness, rig tier: SAC and TD3 trained on it": robustness_rig_offpolicy/report.md
      - "The joint: pam-eval, five controllers": joint_results/report.md
      - "The joint: over training seeds": joint_results/aggregate.md
      - "The joint: 200 sampled joints": joint_robustness/report.md
      - "The joint: the agents over 50 joints": joint_robustness_agents/report.md
      - "The joint: sweep of the payload": joint_sweep_m/report.md
      - "The joint: sweep of the pulley": joint_sweep_r/report.md
      - "The joint: sweep of the co-contraction": joint_sweep_co_contraction/report.md
  - API reference:
      - pam_gym: reference/pam_gym.md
      - pam_gym.controllers: reference/controllers.md
      - pam_gym.baselines: reference/baselines.md
      - pam_gym.eval: reference/eval.md
