# The primary config of `python -m src.sweep <overrides>` (src/train/sweep.py): the whole pipeline's
# settings (config.yaml, what params.yaml holds), where a sweep's jobs read their data and put their
# table, and the Hydra settings every sweep uses. Any of them can be overridden on the command line.
defaults:
  - config
  - _self_

sweep:
  name: null                        # table reports/sweeps/<name>/; null = made from the overrides
  terrain_dir: data/terrain         # build_terrain's output
  roughness_dir: data/roughness     # build_roughness's output
  camera_dir: ${data.camera_root}   # the held-out camera split the kept network is also scored on; null: none
  reports_dir: reports/sweeps
  overwrite: false                  # true: write the table into a <name>/ folder that holds other files too
                                    # (only the sweep's own files there are replaced)
  stages: [segmentation, roughness] # [roughness]: train branches on segmentation_weights only
  segmentation_weights: null        # model.pt for a roughness-only sweep, e.g. models/seg/segnet/model.pt
  threads: null                     # torch threads per job; null = torch's default (one per core)
  # The study's experiments (conf/experiment/, python -m src.sweep +experiment=<name>) run each setting
  # with seeds 0 .. experiments.seeds - 1; summary.csv gives mean +- std over them and compares each
  # setting with `reference` (swept key -> value; default: the first setting).
  figure: null                      # the thesis figure / table the sweep reproduces (set by an experiment)
  reference: {}

hydra:
  mode: MULTIRUN                    # every command is a sweep; hydra.mode=RUN runs one job (no table)
  job:
    chdir: false                    # paths stay relative to where the sweep was started
  sweep:
    dir: outputs/sweeps/${sweep_folder:${sweep.name}}${now:%Y-%m-%d_%H-%M-%S}   # [<sweep.name>/]<time>/<job>/ (git-ignored)
  run:
    dir: outputs/sweeps/run/${now:%Y-%m-%d_%H-%M-%S}
  callbacks:
    sweep_results:                  # sweep.json at the start, the results table at the end
      _target_: src.train.sweep.ResultsTable
