# The lab sensor set (mrac study config/studies/lab.yaml): every strategy with the ideal
# sensors and with a lab's (sensors: lab: accelerometers, stroke, load cell, table
# accelerometer at the lab.* levels; the controllers read the state observer's estimates),
# the lab set with noise of 1 % and 3 % of each lab signal's passive-off peak (its resolution
# and bias as the lab.* defaults), three noise realisations each, and the inverse's voltage
# lag (inverse.voltage_filter). The keys: mr_adaptive_control/study/spec.py.
title: lab sensors
records:
  - {source: el-centro, name: El Centro x5, time_scale: 5.0}
  - {source: kanai-tajimi, name: Kanai-Tajimi, time_scale: 1.0,
     duration: 30.0, omega_g: 15.6, zeta_g: 0.6, pga: 3.0, seed: 0}
delay: 1.0
control_start: 1.0
strategies: [adaptive, lqg, clipped-optimal, passive-on, passive-off]
dampers: [seed]
variants:
  ideal: {}
  lab: {sensors: lab}
  ideal, 20 ms lag: {inverse.voltage_filter: 0.02, strategies: [adaptive, lqg]}
  lab, 20 ms lag: {sensors: lab, inverse.voltage_filter: 0.02, strategies: [adaptive, lqg]}
  lab, noise 1 %: {sensors: lab, noise: 0.01, strategies: [adaptive, lqg, clipped-optimal]}
  lab, noise 3 %: {sensors: lab, noise: 0.03, strategies: [adaptive, lqg, clipped-optimal]}
  lab, noise 1 %, 20 ms lag: {sensors: lab, noise: 0.01, inverse.voltage_filter: 0.02,
                              strategies: [adaptive, lqg]}
  lab, noise 3 %, 20 ms lag: {sensors: lab, noise: 0.03, inverse.voltage_filter: 0.02,
                              strategies: [adaptive, lqg]}
seeds: [0, 1, 2]
out: out/lab
