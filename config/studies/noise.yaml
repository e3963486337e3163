# Sensor noise (mrac study config/studies/noise.yaml): every strategy with noise of 1 % and
# 3 % of each signal's passive-off peak on every sensor, three realisations each, and the
# inverse's voltage lag (inverse.voltage_filter) that keeps the adaptive loop near its
# noise-free response. The keys: mr_adaptive_control/study/spec.py.
title: sensor noise
records:
  - {source: el-centro, name: El Centro x5, time_scale: 5.0}
  - {source: kanai-tajimi, name: Kanai-Tajimi, time_scale: 1.0,
     duration: 30.0, omega_g: 15.6, zeta_g: 0.6, pga: 3.0, seed: 0}
delay: 1.0
control_start: 1.0
strategies: [adaptive, lqg, clipped-optimal, passive-on, passive-off]
dampers: [seed]
variants:
  noise-free: {}
  noise 1 %: {noise: 0.01}
  noise 3 %: {noise: 0.03}
  noise-free, 20 ms lag: {inverse.voltage_filter: 0.02, strategies: [adaptive, lqg]}
  noise 1 %, 20 ms lag: {noise: 0.01, inverse.voltage_filter: 0.02, strategies: [adaptive, lqg]}
  noise 3 %, 20 ms lag: {noise: 0.03, inverse.voltage_filter: 0.02, strategies: [adaptive, lqg]}
seeds: [0, 1, 2]
out: out/noise
