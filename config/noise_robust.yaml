# The fully adaptive loop's options for noisy sensors and the lab set
# (doc/2026-12-21-noise-options.md): within 10 % of its noise-free response and below LQG +
# inverse's RMS at every floor under 1 % and 3 % noise, the lab set and both
# (config/studies/noise_options.yaml), at about +20 % RMS on El Centro x5's floors 2-3
# noise-free. Add it after a scenario file, for every node (with LQG + inverse the identifier
# and the inverse read the observer too; the LQG law filters the sensors itself):
#   graph --ros-args --params-file config/el_centro_adaptive.yaml \
#     --params-file config/noise_robust.yaml
/**:
  ros__parameters:
    observe_ideal_sensors: true     # the ideal set read through the state observer
    observer.ground_zeroing: 1.0    # the lab's table accelerometer zeroed over the quiet 1 s
/**/damper_identifier:
  ros__parameters:
    identifier.observer_gain: 1.0e-4    # the force corrects z_hat of (9), at 1/sigma_1_max
/**/reference_controller:
  ros__parameters:
    reference.washout: 30.0             # rad/s: floor 1 follows the ground below it
/**/inverse_controller:
  ros__parameters:
    inverse.voltage_filter: 0.005       # s
    inverse.delta: 100.0                # N/V: the dead band of (14)
    inverse.observer_gain: 1.0e-4
