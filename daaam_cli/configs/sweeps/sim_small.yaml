# A sweep: the small simulator preset, seeds 1-3, with the default segmenter and with the
# simulator's ground-truth segments (oracle), scored by `daaam eval memory`.
#   daaam sweep configs/sweeps/sim_small.yaml --out sweeps/sim_small -j 2     (or: make sweep SWEEP=... J=2)
#   daaam sweep sweeps/sim_small --report
recordings:                         # paths and globs (relative to this file), or simulator specs
  - sim: {preset: small, seeds: 1-3}
  # - path: ../../../shared/data/7scenes_redkitchen_tsdf     # a dataset folder
  # - path: /data/bags/*.bag                                 # a glob of bags
  #   ground_truth: null    # a `daaam sim` ground_truth.json, for eval memory
  #   questions: null       # NaVQA / OC-NaVQA questions, for eval run (needs an LLM endpoint)
variants:                           # name → config file and/or --set overrides
  default: {}
  oracle:
    set: [map.segmenter.name=oracle]
stages: [ingest, map, describe, optimize, cluster, export]
evaluations: [memory]               # memory (simulator ground truth), run (questions + LLM)
resources: {num_cpus: 1}            # per run, for --engine ray
