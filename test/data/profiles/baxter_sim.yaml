# A simulated cell with the dual-arm Baxter of example-robot-data: the left arm controlled; the right arm, the head and the grippers locked (the locked arm is part of the body filter).
# As config/sim_cell.yaml, with this robot: the URDF and its meshes are in
# test/data/example-robot-data (BSD / Apache-2.0, see the LICENSE files there).
#
#   dia10-bringup test/data/profiles/baxter_sim.yaml
#   dia10-scenario test/data/scenarios/baxter_reach.yaml

/**:
  ros__parameters:
    robot:
      urdf_file: test/data/example-robot-data/robots/baxter_description/urdf/baxter.urdf
      package_dirs: [test/data]
      base_frame: base
      tool_frame: left_gripper
      joints: [left_s0, left_s1, left_e0, left_e1, left_w0, left_w1, left_w2]
      controlled_joints: [left_s0, left_s1, left_e0, left_e1, left_w0, left_w1, left_w2]
      start_configuration: [-0.6, -1.3, 0.0, 1.0, 0.0, 0.5, 0.0]
      # the right arm parked forward and down; head and grippers at 0
      locked_joints: [right_s0, right_s1, right_e0, right_e1, right_w0, right_w1, right_w2]
      locked_positions: [0.6, 0.3, 0.0, 1.2, 0.0, 0.6, 0.0]

bringup:
  ros__parameters:
    # Order: the robot first (joint_states), perception, the controller, then the camera:
    # scenario time starts with its first frame, when the others are (nearly) up.
    nodes: [mock_robot, depth_ingest, cloud_filter, controller, sim_camera]
    shutdown_timeout: 10.0

mock_robot:
  ros__parameters:
    rate_hz: 500.0               # Hz
    watchdog_cycles: 3
    realtime_priority: 70        # SCHED_FIFO, below the controller (docs/realtime.md)

sim_camera:
  ros__parameters:
    scenario_file: test/data/scenarios/baxter_reach.yaml
    resolution: 320x240          # the paper's depth stream
    rate_hz: 30.0
    camera_position: [3.02, 0.438, 0.757]   # 2 m in front of the tool
    camera_rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]
    noise: true
    seed: 1

depth_ingest:
  ros__parameters:
    camera_position: [3.02, 0.438, 0.757]   # as sim_camera
    camera_rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]
    decimation: 2                # 160 x 120 points per frame: enough at 2 cm voxels

cloud_filter:
  ros__parameters:
    method: spheres
    # m. Above the default 0.03: the arm is ~2.3 m from the Kinect, where its depth noise is
    # sigma = k z^2 ~ 13 mm, and with 0.03 m about one frame in three keeps a point of the
    # arm's own surface, a phantom obstacle a few cm from a link (0.05 m: none in 30 frames).
    padding: 0.05
    influence_range: 0.6         # m
    voxel_size: 0.02             # m
    markers_rate: 1.0            # Hz, RViz body markers (default 5)
    # occlusion shadows (docs/perception.md): off with SSM on, as in real_cell.yaml

controller:
  ros__parameters:
    # The 500 Hz loop under SCHED_FIFO 80 (its callbacks 79) with its memory locked, where the
    # system allows it (else the node says so and runs on); markers at 2 Hz (default 10).
    # What each bought on two cores: docs/realtime.md.
    realtime_priority: 80
    marker_rate_hz: 2.0
    rate_hz: 500.0
    kp: 70.0
    ko: 70.0
    alpha: -0.01
    goal_position: [1.02, 0.438, 0.757]     # the tool at the start configuration
    goal_orientation: [-0.071663, 0.770843, 0.058593, 0.630264]
    ee_yield:                    # the live cell gives way by centimetres (core/control/yielding.py)
      enabled: true
      links: true                # and for the arm's links, not only the tool (Y3)
      max_offset: 0.4            # m and m/s: the values dia10-eval's full variant runs with
      link_speed: 0.7
    obstacles:                   # a point group this small is a flying pixel: the yielding
      min_points: 5              # reference must not follow it (ssm.min_points likewise)
    escape:                      # turn the reaction away from a fast person's path
      enabled: true
    ssm:                         # and speed and separation monitoring: the full safety chain
      enabled: true
    reference:
      mode: regulation
