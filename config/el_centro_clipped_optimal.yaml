# The paper's scenario (section V): El Centro NS x1 amplitude played 5x faster, 1 s of quiet
# before it, control from 1 s, clipped-optimal (Dyke et al. 1996). Use with every node:
#   ros2 run mr_adaptive_control <exe> --ros-args --params-file config/el_centro_adaptive.yaml
/**:
  ros__parameters:
    rate_hz: 1000.0
    lockstep: false
    timeout_periods: 3
    fail_safe_voltage: 0.0
    v_max: 2.25
    structure.masses: [98.3, 98.3, 98.3]
    structure.damping: [125.0, 50.0, 50.0]
    structure.stiffness: [526000.0, 684000.0, 684000.0]
    structure.damper_floor: 1
    identifier.sigma_2: 440.0
/**/plant:
  ros__parameters:
    damper.model: seed
    excitation: el-centro
    excitation.scale: 1.0
    excitation.time_scale: 5.0
    excitation.delay: 1.0
    control_start: 1.0
    duration: 12.0
/**/lqg_controller:
  ros__parameters:
    voltage_law: clipped_optimal
/**/graph:
  ros__parameters:
    nodes: [plant, lqg_controller]
