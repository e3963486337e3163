# Transport settings for the nodes as separate processes in real time (README "Speed"): the
# controllers read one /structure/measurement per sample instead of the five sensor topics,
# and the data topics are best effort (real time only; the recorder takes the same setting).
# Add it after a scenario file, for every node:
#   ros2 run mr_adaptive_control <exe> --ros-args \
#     --params-file config/el_centro_adaptive.yaml --params-file config/separate_processes.yaml
/**:
  ros__parameters:
    sensor_bundle: true
    sample_reliability: best_effort
