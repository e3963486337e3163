# Noise robustness against LQG (mrac study config/studies/noise_options.yaml): the adaptive
# loop with the options that keep it near its noise-free response (inverse.voltage_filter,
# identifier.regression_filter, inverse.delta with the z-observer gains of (9),
# observe_ideal_sensors) or below LQG + inverse (reference.washout), under sensor noise of 1 %
# and 3 % of each signal's passive-off peak, the lab sensor set and both; LQG + inverse with
# the same voltage lag, dead band, gains and observer (its identifier and inverse are the
# adaptive loop's; its law filters the sensors itself). Every run zeroes the lab's table
# accelerometer over the quiet first second (observer.ground_zeroing). Variant names:
# "<strategy> <options>; <sensors>". The ratios: test/test_study.py,
# doc/2026-12-21-noise-options.md.
title: noise options
records:
  - {source: el-centro, name: El Centro x5, time_scale: 5.0}
  - {source: kanai-tajimi, name: Kanai-Tajimi, time_scale: 1.0,
     duration: 30.0, omega_g: 15.6, zeta_g: 0.6, pga: 3.0, seed: 0}
delay: 1.0
control_start: 1.0
strategies: [adaptive, lqg]
dampers: [seed]
parameters: {observer.ground_zeroing: 1.0}
variants:
  adaptive lag 20 ms; noise-free: {inverse.voltage_filter: 0.02, strategies: [adaptive]}
  adaptive lag 20 ms; noise 1 %: {inverse.voltage_filter: 0.02, noise: 0.01, strategies: [adaptive]}
  adaptive lag 20 ms; noise 3 %: {inverse.voltage_filter: 0.02, noise: 0.03, strategies: [adaptive]}
  adaptive lag 20 ms; lab: {inverse.voltage_filter: 0.02, sensors: lab, strategies: [adaptive]}
  adaptive lag 20 ms; lab, noise 1 %: {inverse.voltage_filter: 0.02, sensors: lab, noise: 0.01, strategies: [adaptive]}
  adaptive lag 20 ms; lab, noise 3 %: {inverse.voltage_filter: 0.02, sensors: lab, noise: 0.03, strategies: [adaptive]}
  adaptive lag 20 ms, filter 5 ms; noise-free: {inverse.voltage_filter: 0.02, identifier.regression_filter: 0.005, strategies: [adaptive]}
  adaptive lag 20 ms, filter 5 ms; noise 1 %: {inverse.voltage_filter: 0.02, identifier.regression_filter: 0.005, noise: 0.01, strategies: [adaptive]}
  adaptive lag 20 ms, filter 5 ms; noise 3 %: {inverse.voltage_filter: 0.02, identifier.regression_filter: 0.005, noise: 0.03, strategies: [adaptive]}
  adaptive lag 20 ms, filter 5 ms; lab: {inverse.voltage_filter: 0.02, identifier.regression_filter: 0.005, sensors: lab, strategies: [adaptive]}
  adaptive lag 20 ms, filter 5 ms; lab, noise 1 %: {inverse.voltage_filter: 0.02, identifier.regression_filter: 0.005, sensors: lab, noise: 0.01, strategies: [adaptive]}
  adaptive lag 20 ms, filter 5 ms; lab, noise 3 %: {inverse.voltage_filter: 0.02, identifier.regression_filter: 0.005, sensors: lab, noise: 0.03, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms; noise-free: {reference.washout: 30.0, inverse.voltage_filter: 0.005, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms; noise 1 %: {reference.washout: 30.0, inverse.voltage_filter: 0.005, noise: 0.01, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms; noise 3 %: {reference.washout: 30.0, inverse.voltage_filter: 0.005, noise: 0.03, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms; lab: {reference.washout: 30.0, inverse.voltage_filter: 0.005, sensors: lab, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms; lab, noise 1 %: {reference.washout: 30.0, inverse.voltage_filter: 0.005, sensors: lab, noise: 0.01, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms; lab, noise 3 %: {reference.washout: 30.0, inverse.voltage_filter: 0.005, sensors: lab, noise: 0.03, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms, delta 100, L 1e-4, observed; noise-free: {reference.washout: 30.0, inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms, delta 100, L 1e-4, observed; noise 1 %: {reference.washout: 30.0, inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, noise: 0.01, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms, delta 100, L 1e-4, observed; noise 3 %: {reference.washout: 30.0, inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, noise: 0.03, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms, delta 100, L 1e-4, observed; lab: {reference.washout: 30.0, inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, sensors: lab, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms, delta 100, L 1e-4, observed; lab, noise 1 %: {reference.washout: 30.0, inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, sensors: lab, noise: 0.01, strategies: [adaptive]}
  adaptive washout 30, lag 5 ms, delta 100, L 1e-4, observed; lab, noise 3 %: {reference.washout: 30.0, inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, sensors: lab, noise: 0.03, strategies: [adaptive]}
  lqg lag 20 ms; noise-free: {inverse.voltage_filter: 0.02, strategies: [lqg]}
  lqg lag 20 ms; noise 1 %: {inverse.voltage_filter: 0.02, noise: 0.01, strategies: [lqg]}
  lqg lag 20 ms; noise 3 %: {inverse.voltage_filter: 0.02, noise: 0.03, strategies: [lqg]}
  lqg lag 20 ms; lab: {inverse.voltage_filter: 0.02, sensors: lab, strategies: [lqg]}
  lqg lag 20 ms; lab, noise 1 %: {inverse.voltage_filter: 0.02, sensors: lab, noise: 0.01, strategies: [lqg]}
  lqg lag 20 ms; lab, noise 3 %: {inverse.voltage_filter: 0.02, sensors: lab, noise: 0.03, strategies: [lqg]}
  lqg lag 5 ms; noise-free: {inverse.voltage_filter: 0.005, strategies: [lqg]}
  lqg lag 5 ms; noise 1 %: {inverse.voltage_filter: 0.005, noise: 0.01, strategies: [lqg]}
  lqg lag 5 ms; noise 3 %: {inverse.voltage_filter: 0.005, noise: 0.03, strategies: [lqg]}
  lqg lag 5 ms; lab: {inverse.voltage_filter: 0.005, sensors: lab, strategies: [lqg]}
  lqg lag 5 ms; lab, noise 1 %: {inverse.voltage_filter: 0.005, sensors: lab, noise: 0.01, strategies: [lqg]}
  lqg lag 5 ms; lab, noise 3 %: {inverse.voltage_filter: 0.005, sensors: lab, noise: 0.03, strategies: [lqg]}
  lqg lag 5 ms, delta 100, L 1e-4, observed; noise-free: {inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, strategies: [lqg]}
  lqg lag 5 ms, delta 100, L 1e-4, observed; noise 1 %: {inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, noise: 0.01, strategies: [lqg]}
  lqg lag 5 ms, delta 100, L 1e-4, observed; noise 3 %: {inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, noise: 0.03, strategies: [lqg]}
  lqg lag 5 ms, delta 100, L 1e-4, observed; lab: {inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, sensors: lab, strategies: [lqg]}
  lqg lag 5 ms, delta 100, L 1e-4, observed; lab, noise 1 %: {inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, sensors: lab, noise: 0.01, strategies: [lqg]}
  lqg lag 5 ms, delta 100, L 1e-4, observed; lab, noise 3 %: {inverse.voltage_filter: 0.005, inverse.delta: 100.0, identifier.observer_gain: 1.0e-4, inverse.observer_gain: 1.0e-4, observe_ideal_sensors: true, sensors: lab, noise: 0.03, strategies: [lqg]}
seeds: [0, 1, 2]
out: out/noise_options
