# dia10_avoidance default profile: the Motoman DIA10 cell of the paper (docs/robot.md).
# A ROS 2 params file: `<node> --ros-args --params-file config/dia10.yaml`.
# Robot-wide values sit under /** so every node agrees on them; each node has its section.
# Every value is validated at start-up (dia10_avoidance/core/*_config.py holds the schemas,
# with units and allowed ranges).

/**:
  ros__parameters:
    robot:
      urdf_file: package://dia10_avoidance/urdf/dia10.urdf
      robot_description: ''
      base_frame: base_link
      tool_frame: tool0
      # All 15 joints, in joint_states order.
      joints: [torso_joint_b1,
               arm_left_joint_1_s, arm_left_joint_2_l, arm_left_joint_3_e, arm_left_joint_4_u,
               arm_left_joint_5_r, arm_left_joint_6_b, arm_left_joint_7_t,
               arm_right_joint_1_s, arm_right_joint_2_l, arm_right_joint_3_e,
               arm_right_joint_4_u, arm_right_joint_5_r, arm_right_joint_6_b,
               arm_right_joint_7_t]
      # The controlled chain of the paper: torso + left arm, n = 8 (command order).
      controlled_joints: [torso_joint_b1,
                          arm_left_joint_1_s, arm_left_joint_2_l, arm_left_joint_3_e,
                          arm_left_joint_4_u, arm_left_joint_5_r, arm_left_joint_6_b,
                          arm_left_joint_7_t]
      # q0 (rad): tool at p0 = [0.816, 0.656, 1.337] m with R0 = I; right arm parked.
      start_configuration: [-1.011403867, 0.667953193, 0.55403575, -0.532525326,
                            0.746978893, -0.211271758, -1.189476527, 0.815239505,
                            0.0, 1.4, 0.0, 1.0, 0.0, 0.5, 0.0]
      sphere_spacing: 0.1        # m, largest gap d between sphere centres (Step 3)

controller:
  ros__parameters:
    rate_hz: 500.0               # Hz
    kp: 70.0                     # K_p, 1/s (eq. 11)
    ko: 70.0                     # K_o, rad/s (eq. 13)
    alpha: -0.01                 # null-space gain (eq. 15), negative: descends U
    link_gain: 5.0               # k_LO (eq. 16-17)
    link_eta_lim: 0.6            # eta_lim, m
    ee_v_max: 0.35               # v_max, m/s (eq. 19)
    ee_rho: 0.6                  # rho, m
    ee_b: 9.0                    # b
    goal_position: [0.816, 0.656, 1.337]     # p0 of Experiment 1, m
    goal_orientation: [0.0, 0.0, 0.0, 1.0]   # R0 = I as [x, y, z, w]
    link_avoidance: true         # null-space link repulsion (eq. 14-17)
    ee_avoidance: true           # end-effector repulsion (eq. 18-22)
    realtime_priority: 0         # SCHED_FIFO priority of the loop, 0 = normal scheduling
    marker_rate_hz: 10.0         # Hz, ~/markers (0 = none)
    diagnostics_rate_hz: 1.0     # Hz
    status_rate_hz: 10.0         # Hz, ~/status also on every change
    limits:
      velocity_scale: 1.0        # of the URDF joint velocity limits
      max_acceleration: [10.0]   # rad/s^2, one for all joints or one per joint
      position_margin: 0.02      # rad kept from every URDF position limit
      max_tool_speed: 0.5        # m/s
      max_tool_angular_speed: 1.0  # rad/s
      weight_max: 10000.0        # cap of W_ii (eq. 8)
    singularity:
      threshold: 0.05            # sigma_min of J W^-1/2 where damping starts
      damping: 0.05              # lambda_max at sigma_min = 0
    safety:
      joint_state_timeout_cycles: 5   # older joint state: zero command
      obstacle_timeout: 0.15     # s, older (or no) obstacle data is stale
      stale_obstacle_action: slow     # slow | stop
      reduced_tool_speed: 0.25   # m/s with stale obstacle data
    obstacles:
      cluster_tolerance: 0.1     # m, touching voxels of this size are one obstacle
      max_obstacles: 16
      min_distance: 0.01         # m, floor of eta (fields finite inside a sphere)
      min_points: 1              # smaller point groups are noise, not obstacles (1: the paper)
    reference:
      mode: regulation           # regulation (Experiment 1) | waypoints (Experiment 2)
      # Experiment 2: a 0.2 m square in the plane x = 0.816 m around p0 (x, y, z per point)
      waypoints: [0.816, 0.556, 1.237, 0.816, 0.756, 1.237,
                  0.816, 0.756, 1.437, 0.816, 0.556, 1.437]
      dwell: 0.5                 # s at each way-point
      loop: true
      speed: 0.15                # m/s, peak of a planned segment
      acceleration: 0.5          # m/s^2
      angular_speed: 0.5         # rad/s
      angular_acceleration: 1.0  # rad/s^2
      replan_error: 0.01         # m: a new goal starts from the measured pose beyond this
    ee_yield:                    # beyond eq. 22 (core/control/yielding.py); off = the paper's law
      enabled: false
      return_rate: 2.0           # 1/s, k_y: the offset relaxes back to the task
      max_offset: 0.1            # m (larger offsets stalled Experiment 2 at a joint limit)
      links: false               # the links' fields drive the offset too (Y3)
      link_speed: 0.35           # m/s, V of Y3
    tracking:                    # obstacle velocities for escape and SSM (docs/escape_and_ssm.md)
      voxel_size: 0.05           # m
      cluster_radius: 0.1        # m
      confirm_hits: 3            # frames before a track reports a velocity
      split_share: 0.5           # a new cluster mostly where a confirmed track was: a piece (T5)
    escape:                      # beyond eq. 22: turn f_r away from a fast obstacle's path
      enabled: false             # off = the paper's law
      rate_threshold: 1.0        # Vdot_r_max of the paper, m/s^2
      slope: 9.0                 # c of the paper
    ssm:                         # ISO/TS 15066 speed and separation monitoring
      enabled: false             # off = the paper's method; on in real_cell.yaml
      unknown_person_speed: 1.6  # m/s, when the tracker does not know it
      reaction_time: 0.1         # s
      sensor_latency: 0.1        # s
      stop_time: 0.3             # s
      stop_distance: 0.05        # m
      intrusion_distance: 0.1    # m, C
      slow_margin: 0.3           # m: slows from S_p + margin, stops at S_p
      evade_in_stop: false       # true: below S_p back away from anyone near (EVADING, beyond
                                 # the standard); false: the standard's protective stop
      evade_range: 1.0           # m
      evade_speed: 0.8           # m/s (the joint velocity limits still apply)
      monitor_range: 3.0         # m
      reach_over: false          # true: allow for an arm reaching on out of the view (needs
      reach_over_distance: 0.85  # m    the cameras of controller.unseen)
      reach_over_margin: 0.1     # m
    topics:
      command: forward_velocity_controller/commands
      joint_states: joint_states
      obstacles: obstacles/points
      goal: goal_pose

depth_ingest:
  ros__parameters:
    image_topic: camera/depth/image_raw          # 16UC1 mm (0 invalid) or 32FC1 m (NaN)
    camera_info_topic: camera/depth/camera_info
    cloud_topic: obstacles/cloud_raw             # base frame, x y z float32
    min_range: 0.8               # m, Kinect default range
    max_range: 4.0               # m
    camera_position: [2.25, 0.0, 0.96]                            # m, in front, facing
    camera_rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]    # rad, optical frame
    # camera_quaternion: [x, y, z, w]   replaces camera_rpy when given
    # intrinsics: [fx, fy, cx, cy]       px, replaces K (for cameras that publish K[0] = 0)
    workspace_min: [-2.2, -2.2, 0.1]   # m, crop box: arm reach + range of influence,
    workspace_max: [2.2, 2.2, 3.3]     # m  above the floor
    decimation: 1                # every n-th pixel and row
    diagnostics_period: 1.0      # s

cloud_filter:
  ros__parameters:
    cloud_topics: [obstacles/cloud_raw]   # one per camera; fused
    joint_states_topic: joint_states      # all 15 joints
    points_topic: obstacles/points
    markers_topic: obstacles/body_markers
    markers_rate: 5.0            # Hz, 0 = off
    method: spheres              # spheres (Steps 1-6) or capsules
    padding: 0.05                # m: above the Kinect noise at the arm (~1.3 cm at 2.3 m)
    influence_range: 0.6         # m, eta_lim: farther points are dropped
    voxel_size: 0.02             # m, 0 = no downsampling
    max_points: 4000             # cap; the points nearest to the body are kept
    joint_state_tolerance: 0.05  # s, pose at the cloud's stamp or the cloud is dropped
    joint_buffer_duration: 2.0   # s
    # Occlusion shadows (core/perception/occlusion.py): the space behind each obstacle point, seen from
    # its camera, counts as occupied to this depth (0: off, as in the paper).
    occlusion_depth: 0.0         # m (0.4: docs/perception.md; one camera only)
    occlusion_step: 0.04         # m between shadow points along the ray
    # viewpoints: [2.25, 0.0, 0.96]   # m, each cloud_topics camera's camera_position
    fusion_max_age: 0.1          # s, other cameras' clouds fused when this fresh
    diagnostics_period: 1.0      # s

mock_robot:
  ros__parameters:
    rate_hz: 500.0               # Hz
    watchdog_cycles: 3           # cycles without a valid command, then ramp to rest
    max_deceleration: 5.0        # rad/s^2, watchdog ramp

# The HSC UDP link (docs/hsc_protocol.md, version 2). Both ends on loopback by default; for
# the real NX100 set robot_address/robot_port. HMAC: set key_file or key_env (never the key
# itself); without a key the link is CRC-32 only, unauthenticated (simulator and benches).
hsc_bridge:
  ros__parameters:
    rate_hz: 500.0               # Hz, one command packet per cycle
    local_address: 127.0.0.1
    local_port: 50050
    robot_address: 127.0.0.1     # state packets from any other endpoint are rejected
    robot_port: 50051
    command_timeout: 0.010       # s, older controller commands become zero velocity
    robot_timeout: 0.050         # s, robot silence beyond this is a fault
    echo_window: 25              # a state must echo one of the last 25 packets sent
    hello_after: 0.020           # s without a fresh state: say hello again
    key_file: ''
    key_env: ''

mock_nx100:
  ros__parameters:
    rate_hz: 500.0               # Hz
    bind_address: 127.0.0.1
    bind_port: 50051
    peer_address: 127.0.0.1      # the bound host: commands from elsewhere are rejected
    peer_port: 50050
    watchdog_cycles: 3           # cycles without a valid command, then ramp to rest
    max_deceleration: 5.0        # rad/s^2, watchdog ramp
    max_acceleration: 20.0       # rad/s^2, velocity change while tracking
    echo_window: 8               # a command must echo one of the last 8 states: never older
    key_file: ''
    key_env: ''

bag_player:
  ros__parameters:
    bag: ''                      # rosbag2 directory or .mcap/.db3 file: set it to replay
    rate: 1.0                    # playback speed factor
    loop: false
    publish_clock: false         # /clock for nodes with use_sim_time

# The simulated Kinect (ray cast of the robot at its joint states, a scenario's people, the
# room) for the live simulated cell (config/sim_cell.yaml) and the demo.
sim_camera:
  ros__parameters:
    scenario_file: ''            # scenario YAML whose people are rendered ('' = nobody)
    resolution: 320x240          # or 640x480 (Kinect v1 intrinsics for each)
    rate_hz: 30.0                # Hz, absolute deadlines
    camera_position: [2.25, 0.0, 0.96]                            # m, as depth_ingest
    camera_rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]    # rad, optical frame
    noise: true                  # z^2 noise, range gate, edge dropouts (sim/kinect.py)
    seed: 0
    min_range: 0.8               # m
    max_range: 4.0               # m
    frame_id: camera_depth_optical_frame
    image_topic: camera/depth/image_raw          # 16UC1 mm, 0 = no reading
    camera_info_topic: camera/depth/camera_info
    joint_states_topic: joint_states
    diagnostics_period: 1.0      # s

# dia10-bringup (not a node): the nodes `dia10-bringup <profile>` starts from this file.
bringup:
  ros__parameters:
    nodes: [mock_robot]
    shutdown_timeout: 10.0       # s, SIGINT grace before SIGTERM, then SIGKILL
