# The drift-versus-acceleration trade-off of the fully adaptive loop over its reference
# model's choices (the sliding gain kappa and the reference damping zeta of (16)), with
# passive-off, passive-on, clipped-optimal and LQG + inverse placed on it:
#   mrac study config/studies/tradeoff.yaml   ->  out/tradeoff/figures/tradeoff.png
# On El Centro x5 and a 30 s Kanai-Tajimi record, with the paper's damper model and the
# Spencer damper as plant. The keys: mr_adaptive_control/study/spec.py.
title: trade-off over the reference model
records:
  - {source: el-centro, name: El Centro x5, time_scale: 5.0}
  - {source: kanai-tajimi, name: Kanai-Tajimi, time_scale: 1.0, duration: 30.0, seed: 0}
strategies: [adaptive, passive-off, passive-on, clipped-optimal, lqg]
dampers: [seed, spencer]
variants:
  baselines: {strategies: [passive-off, passive-on, clipped-optimal, lqg]}
  kappa 3e3, zeta 0.7: {strategies: [adaptive], reference.kappa: 3000.0}
  kappa 1e4, zeta 0.7: {strategies: [adaptive]}                    # the package's defaults
  kappa 3e4, zeta 0.7: {strategies: [adaptive], reference.kappa: 30000.0}
  kappa 3e3, zeta 1.5: {strategies: [adaptive], reference.kappa: 3000.0, reference.zeta: 1.5}
  kappa 1e4, zeta 1.5: {strategies: [adaptive], reference.zeta: 1.5}
  kappa 3e4, zeta 1.5: {strategies: [adaptive], reference.kappa: 30000.0, reference.zeta: 1.5}
  kappa 3e3, zeta 3: {strategies: [adaptive], reference.kappa: 3000.0, reference.zeta: 3.0}
  kappa 1e4, zeta 3: {strategies: [adaptive], reference.zeta: 3.0}
  kappa 3e4, zeta 3: {strategies: [adaptive], reference.kappa: 30000.0, reference.zeta: 3.0}
tradeoff: [J_rms_drift, J_rms_accel]
out: out/tradeoff
