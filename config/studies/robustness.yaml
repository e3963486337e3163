# The robustness study of `mrac robustness` (also: mrac study config/studies/robustness.yaml).
# The fully adaptive loop, LQG + inverse and passive-on on the paper's structure, with one
# plant/model mismatch at a time; every run is normalised by the uncontrolled structure on
# the same record. The keys are those of mr_adaptive_control/study/spec.py.
title: robustness
records:
  - {source: el-centro, name: El Centro x5, time_scale: 5.0}     # the paper's scenario
  - {source: kanai-tajimi, name: Kanai-Tajimi, time_scale: 1.0,  # 30 s, firm soil, PGA 3 m/s2
     duration: 30.0, omega_g: 15.6, zeta_g: 0.6, pga: 3.0, seed: 0}
delay: 1.0                  # s of quiet before the record; control from 1 s
control_start: 1.0
strategies: [adaptive, lqg, passive-on]
dampers: [seed]
variants:
  nominal: {}
  Spencer damper: {damper: spencer}                # the plant's damper is not the model's
  k, c, m +30 %: {structure_error: 0.3}            # the controllers' nominal structure is off
  k, c, m -30 %: {structure_error: -0.3}
  noise 1 % of peak: {noise: 0.01}                 # of each signal's passive-off peak
  delay 3 samples: {voltage_delay: 3}
  5 % of voltages lost: {voltage_drop: 0.05}
out: out/robustness
