# The lab sensor set (mrac study config/studies/lab.yaml): every strategy with the ideal
# sensors and with a lab's (sensors: lab: accelerometers, stroke, load cell and table
# accelerometer at the lab.* levels; the identifier, reference and inverse read the state
# observer's estimates, the LQG law filters the lab's sensors itself), three noise
# realisations, the inverse's voltage lag (inverse.voltage_filter), and the observer without
# its sensor-offset states. The keys:
# mr_adaptive_control/study/spec.py. The lab set with more noise: doc/2026-12-21-lab-sensors.md.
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
  lab, no offset states: {sensors: lab, observer.acceleration_bias_drift: 0.0,
                          observer.stroke_bias_drift: 0.0, strategies: [adaptive, lqg]}
seeds: [0, 1, 2]
out: out/lab
