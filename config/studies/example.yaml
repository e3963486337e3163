# An incremental study to start from (mrac study config/studies/example.yaml): three
# strategies on El Centro x5 and two synthetic Kanai-Tajimi records, at three amplitudes,
# with the controllers' nominal structure right and 30 % off. The keys:
# mr_adaptive_control/study/spec.py.
title: example
records:
  - {source: el-centro, name: El Centro x5, time_scale: 5.0}
  - {source: kanai-tajimi, count: 2, seed: 1, duration: 20.0, pga: 3.0}   # seeds 1 and 2
  # - records/*.AT2          # your PEER NGA-West2 files (paths are from this file's folder)
amplitudes: [0.5, 1.0, 1.5]
strategies: [adaptive, lqg, passive-on]
dampers: [seed]
variants:
  nominal: {}
  k, c, m +30 %: {structure_error: 0.3}  # or noise: 0.01, voltage_delay: 3, any parameter
seeds: [0]
parameters: {}               # overrides of every run by parameter name (mrac params)
story_heights: [1.0, 1.0, 1.0]
out: out/example
