rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 3000000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 27326
  topics_with_message_count:
  - topic_metadata:
      name: /ground/acceleration
      type: geometry_msgs/msg/AccelStamped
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
      type_description_hash: RIHS01_ef1df9eabae0a708cc049a061ebcddc4e2a5f745730100ba680e086a9698b165
    message_count: 3001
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
    message_count: 3001
  - topic_metadata:
      name: /structure/acceleration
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
    message_count: 3001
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
    message_count: 3001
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
    message_count: 3001
  - topic_metadata:
      name: /structure/measurement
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
    message_count: 0
  - topic_metadata:
      name: /damper/force_command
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
    message_count: 3001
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
    message_count: 3001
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
    message_count: 3001
  - topic_metadata:
      name: /reference_controller/state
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
    message_count: 3001
  - topic_metadata:
      name: /lqg_controller/state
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
    message_count: 0
  - topic_metadata:
      name: /plant/running
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 1
        reliability: reliable
        durability: transient_local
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
    message_count: 2
  - topic_metadata:
      name: /diagnostics
      type: diagnostic_msgs/msg/DiagnosticArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_last
        depth: 10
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
      type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
    message_count: 14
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
    message_count: 301
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - el-centro-adaptive_0.mcap
  files:
  - path: el-centro-adaptive_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 0
    message_count: 27326
  custom_data:
    mr_adaptive_control.version: 0.1.0
    scenario: el-centro-x5
    run_parameters: '{"rate_hz": 1000.0, "lockstep": false, "timeout_periods": 3,
      "fail_safe_voltage": 0.0, "diagnostics_period": 1.0, "intra_process": true,
      "sample_reliability": "reliable", "sensor_bundle": false, "structure.masses":
      [98.3, 98.3, 98.3], "structure.damping": [125.0, 50.0, 50.0], "structure.stiffness":
      [526000.0, 684000.0, 684000.0], "structure.damper_floor": 1, "v_max": 2.25,
      "damper.model": "seed", "mismatch.mass": 1.0, "mismatch.damping": 1.0, "mismatch.stiffness":
      1.0, "excitation": "el-centro", "excitation.scale": 1.0, "excitation.time_scale":
      5.0, "excitation.delay": 1.0, "duration": 3.0, "control_start": 1.0, "substeps":
      0, "noise.x": 0.0, "noise.xd": 0.0, "noise.abs_acc": 0.0, "noise.ground_acc":
      0.0, "noise.force": 0.0, "noise.seed": 0, "fault.voltage_delay": 0, "fault.voltage_drop":
      0.0, "fault.seed": 0, "lockstep_timeout": 2.0, "autostart": true, "start_delay":
      0.5, "min_subscribers": 1, "identifier.sigma_2": 440.0, "identifier.theta_0":
      [0.0, 0.0, 0.0, 0.0, 0.0], "identifier.gamma_0": 10000.0, "identifier.lambda_1":
      0.5, "identifier.lambda_2": 1.0, "identifier.rho": 1.0, "identifier.observer_gain":
      0.0, "identifier.sigma_1_min": 10.0, "identifier.sigma_1_max": 10000.0, "identifier.s0a0_min":
      50.0, "identifier.scale": [0.001, 0.001, 0.0001, 0.1, 0.1], "identifier.trace_max":
      1000000.0, "identifier.known_s0a0": 600.0, "identifier.voltage_lag": 0.0, "identifier.sigma_a_max":
      1500000.0, "identifier.sigma_0_max": 6000000.0, "identifier.sigma_b_max": 50000.0,
      "identifier.s0a0_max": 1200.0, "identifier.force_max": 50000.0, "identifier.stroke_rate_max":
      2.0, "identifier.stroke_accel_max": 50.0, "identifier.epsilon_max": 500.0, "reference.omega":
      0.5, "reference.zeta": 0.7, "reference.kappa": 10000.0, "reference.gain": [100000000000.0,
      100000000000.0, 100000.0, 100000.0, 100000.0], "reference.theta_0": [0.0, 0.0,
      0.0, 0.0, 0.0], "reference.theta_min": [0.0, -1368000.0, 0.0, -100.0, 0.0],
      "reference.theta_max": [2420000.0, 0.0, 350.0, 0.0, 196.6], "reference.leakage":
      1.0, "reference.theta_prior": [0.0, 0.0, 0.0, 0.0, 0.0], "reference.m1_nominal":
      98.3, "reference.force_limit": 0.0, "inverse.delta": 10.0, "inverse.observer_gain":
      0.0, "lqg.acc_weight": 1.0, "lqg.force_weight": 2e-06, "lqg.drift_weight": 0.0,
      "lqg.measured_floors": [1, 2], "lqg.process_noise_std": 0.5, "lqg.displacement_noise_std":
      1e-05, "lqg.velocity_noise_std": 0.001, "voltage_law": "none"}'
    strategy: adaptive
    source: node graph (harness lockstep graph, RecorderNode)
  ros_distro: jazzy
