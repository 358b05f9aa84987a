# Primary config. The schema (every key, type and default) is caher/config.py:Config.
defaults:
  - schema
  - algo: td3_caher
  - task: push
  - _self_

hydra:
  run:
    dir: runs/${algo}-${task.name}-s${seed}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
