# Primary config. The schema (every key, type and default) is caher/config.py:Config.
defaults:
  - schema
  - algo: td3_caher
  - task: push
  - _self_

hydra:
  run:
    # the run dir itself (experiments/train.py _hydra_run_dir), so that Hydra writes nothing outside it
    dir: ${caher_run_dir:${resume},${run_dir},runs/${algo}-${task.name}-s${seed}/${now:%Y-%m-%d_%H-%M-%S}}
  output_subdir: ${caher_hydra_subdir:${resume}}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  help:
    app_name: caher-train
    header: |
      caher-train: train one agent on one task, from a typed config (caher/config.py).
      Examples: caher-train algo=td3_caher task=push seed=1 | caher-train resume=<run dir> train.epochs=40
    footer: |
      Every key, type and default: caher/config.py. Presets: experiments/conf/algo/*.yaml (docs/presets.md).
      Sweeps of the paper's experiments: caher-sweep (docs/sweeps.md).
