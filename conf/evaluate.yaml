# Re-evaluate saved models on the held-out wear levels and write one combined report:
# `python scripts/evaluate.py run_dirs='[runs/train/runs/..._cnn, ...]'`.
defaults:
  - _self_
  - paths: default
  - data: default
  - split: wear_levels
  - logger: mlflow

task_name: evaluate
seed: 0
torch_threads: 2
# Training run directories (each with model/cnn.pt or model/<name>.skops).
run_dirs: ???
# Also write the report to this directory (e.g. runs/latest); null: only the run directory.
latest_dir: null
evaluate:
  slip_bins: [-1.0, -0.05, -0.02, -0.005, 0.005, 0.02, 0.05, 1.0]
  load_bins_N: [0.0, 3000.0, 4000.0, 5000.0, 6000.0, 1.0e9]

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
