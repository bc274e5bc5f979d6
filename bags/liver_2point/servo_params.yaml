modal_servo:
  ros__parameters:
    graph:
      size: [0.03, 0.045, 0.0025]
      squareness: [1.0, 1.0]
      node_count: 418
      young_modulus: 1000000000.0
      poisson_ratio: 0.4
      mass: 0.05
      num_modes: 20
      mode_indices: [0]
      stiffness_scale: normalized
      fit: true
      pose_mode: moments
    propagation:
      c: 2.0
      r_s_initial: 2.0
      r_s_running: .inf
    features:
      normalize: points
      camera_facing: true
      factored: true
      outlier_radius: 10.0
      min_points: 10
      max_points: 3000
    controller:
      rate_hz: 15.0
      k_s: 0.1
      k: 0.65
      k_d: 0.1
      gamma: 800.0
      theta_min: 0.05
      theta_max: 20.0
      rotation: false
      tick_on_cloud: false
      law: noise_floor
      time_constant: 0.1
      noise_threshold: 1.0
      converge_noise: 1.5
      region_count: 8
      residual_share: 0.5
      single_residual_length: 1.0
      residual_guard: true
      region_time_constant: 0.15
      rotation_time_constant: 0.5
      turn_share: 1.0
      modal_term: never
      adaptation: estimate
      stall_travel: 0.01
      converge_rel_tol: 0.1
      converge_speed: 0.05
      converge_ticks: 15
      stop_on_convergence: true
      resume_factor: 2.0
    local_jacobian:
      probe_step: 0.002
      probe_frames: 3
      step_frames: 6
      settle_ticks: 1
      position_tol: 0.0001
      position_gain: 8.0
      pose_timeout: 3.0
      damping: 0.001
      max_step: 0.01
      min_step: 0.0002
      stall_window: 2.0
      stall_fraction: 0.05
      polish_gain: 0.5
      stall_motion: 0.0005
      polish_time: 8.0
      max_probes: 2
      max_travel: 0.03
      whiten: true
    gate:
      enabled: true
      count_jump: 0.15
      count_sigma: 5.0
      innovation: 6.0
      extent_margin: 0.3
      extent_fraction: 0.05
      settle_ticks: 5
      max_hold: 5.0
    frames:
      base_frame: base_link
      camera_frame: camera_optical_frame
      camera_to_base: [0.0, -0.05, 0.45, 0.9984697628555457, 0.0, 0.0, -0.055300385741788013]
      source: parameter
      ee_frame: ''
      tf_timeout: 0.05
      grasp_offset: [0.0, 0.0, 0.0]
    safety:
      max_travel: 0.1
      max_turn: 0.8
      min_separation: 0.03
      max_linear_speed: 0.02
      max_angular_speed: 0.2
      cloud_timeout: 0.5
      pose_timeout: 0.2
      require_enable: false
      enable_timeout: 0.2
      workspace_min: [-10.0, -10.0, -10.0]
      workspace_max: [10.0, 10.0, 10.0]
    moveit:
      status_topic: ''
    manipulators: [arm0, arm1]
    twist_stamped: false
    goal:
      store: ''
      resume: false
    goal_cloud_path: ''
    autostart: false
