rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 5998000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 35994
  topics_with_message_count:
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 1
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: system_default
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 5999
  - topic_metadata:
      name: /structure/state
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 50
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: system_default
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 5999
  - topic_metadata:
      name: /damper/force
      type: geometry_msgs/msg/WrenchStamped
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 50
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: system_default
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77
    message_count: 5999
  - topic_metadata:
      name: /damper/applied_voltage
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 50
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: system_default
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 5999
  - topic_metadata:
      name: /damper/voltage
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 50
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: system_default
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 5999
  - topic_metadata:
      name: /damper/estimate
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 50
        reliability: reliable
        durability: volatile
        deadline:
          sec: 0
          nsec: 0
        lifespan:
          sec: 0
          nsec: 0
        liveliness: system_default
        liveliness_lease_duration:
          sec: 0
          nsec: 0
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 5999
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - section-3c-identification_0.mcap
  files:
  - path: section-3c-identification_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 0
    message_count: 35994
  custom_data:
    mr_adaptive_control.version: 0.1.0
    scenario: section-3c
    strategy: identification
    source: 'core objects: PaperDamper with a prescribed stroke rate (El Centro NS
      ground velocity) and random voltage, AdaptiveIdentifier'
    run_parameters: '{"v_max": 2.25, "identifier.sigma_2": 440.0, "identifier.theta_0":
      [0.0, 0.0, 0.0, 0.0, 0.0], "identifier.gamma_0": 10000.0, "identifier.lambda_1":
      0.5, "identifier.lambda_2": 1.0, "identifier.rho": 1.0, "identifier.observer_gain":
      0.0, "identifier.sigma_1_min": 10.0, "identifier.sigma_1_max": 10000.0, "identifier.s0a0_min":
      50.0, "identifier.scale": [0.001, 0.001, 0.0001, 0.1, 0.1], "identifier.trace_max":
      1000000.0, "identifier.known_s0a0": 600.0, "identifier.voltage_lag": 0.0, "identifier.sigma_a_max":
      1500000.0, "identifier.sigma_0_max": 6000000.0, "identifier.sigma_b_max": 50000.0,
      "identifier.s0a0_max": 1200.0, "identifier.force_max": 50000.0, "identifier.stroke_rate_max":
      2.0, "identifier.stroke_accel_max": 50.0, "identifier.epsilon_max": 500.0, "rate_hz":
      1000.0, "damper.model": "seed"}'
  ros_distro: jazzy
