# THE PROFILE TO EDIT FOR A REAL ROBOT AND KINECT (README.md, "Real robot and Kinect").
#
# A Kinect driver (not part of this package: start it yourself, e.g.
#   ros2 launch openni2_camera camera_only.launch.py      (namespace /camera)
#   ros2 run kinect_ros2 kinect_ros2_node                  (freenect)
# ) publishes depth; depth_ingest reads it through the remapping rules below, then
# cloud_filter -> controller -> hsc_bridge -> UDP -> the NX100 HSC task
# (docs/hsc_protocol.md), whose joint states come back through the bridge.
#
#   dia10-bringup real_cell --list   # check what would start (nothing is sent)
#   dia10-bringup real_cell          # on the robot network, after editing below
#
# Edit before use:
#  1. the driver's topics in bringup.remaps (openni2: /camera/depth/image_raw and
#     /camera/depth/camera_info, 16UC1 mm; freenect: /depth/image_raw, /depth/camera_info);
#  2. the Kinect pose measured in your cell: depth_ingest.camera_position / camera_rpy
#     (or camera_quaternion), the optical frame in base_link (eq. 24) (and the same
#     position in cloud_filter.viewpoints if you turn the occlusion shadows on);
#  3. hsc_bridge.local_address (this PC's address on the robot network) and
#     robot_address / robot_port (the NX100); packets from any other endpoint are rejected;
#  4. the HMAC key: key_file (a file readable only by you, >= 16 bytes) or key_env (an
#     environment variable): never the key itself in this file. The NX100 task uses the
#     same key. Without a key the link has a CRC-32 only (no authentication).
#  5. robot.urdf_file: your calibrated URDF, and robot.start_configuration is ignored by
#     the real arm (it only seeds the controller's template before the first joint state).
# The addresses below are placeholders of the documentation range 192.0.2.0/24 (RFC 5737).

/**:
  ros__parameters:
    robot:
      urdf_file: package://dia10_avoidance/urdf/dia10.urdf   # 5. your calibrated URDF
      base_frame: base_link
      tool_frame: tool0

bringup:
  ros__parameters:
    nodes: [hsc_bridge, depth_ingest, cloud_filter, controller]
    # 1. the Kinect driver's topics -> depth_ingest's inputs
    remaps: ['depth_ingest:camera/depth/image_raw:=/camera/depth/image_raw',
             'depth_ingest:camera/depth/camera_info:=/camera/depth/camera_info']
    shutdown_timeout: 10.0

depth_ingest:
  ros__parameters:
    # 2. the Kinect pose in base_link, measured in your cell (here: the paper's)
    camera_position: [2.25, 0.0, 0.96]
    camera_rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]
    min_range: 0.8
    max_range: 4.0
    decimation: 2

cloud_filter:
  ros__parameters:
    padding: 0.05                # m: more than the Kinect's noise at the arm's depth
    influence_range: 0.6
    voxel_size: 0.02
    # Occlusion shadows (core/perception/occlusion.py, docs/perception.md): what hides behind a seen
    # point, up to 0.4 m along the Kinect's ray, counts as occupied. Off here: with SSM on
    # (below) the evasive stop then takes the arm farther and the task resumes seconds
    # later; for a cell that runs the avoidance without SSM, set (one camera only):
    # occlusion_depth: 0.4         # m
    # viewpoints: [2.25, 0.0, 0.96]  # 2. m, = depth_ingest.camera_position (keep them equal)

controller:
  ros__parameters:
    ee_yield:                    # give way by centimetres, not f_r/K_p = 5 mm (core/control/yielding.py)
      enabled: true
      links: true                # and for the arm's links, not only the tool (Y3)
      proportional: true         # in proportion to the threat, still for a still person (T1-T3)
    posture:                     # back toward the start posture and off the joint limits in the
      enabled: true              # null space, faded out near people (docs/controller.md, P1-P6)
    unseen:                      # the yield and the escape move nothing out of the Kinect's view
      enabled: true              # (docs/controller.md, U1-U3); keep in step with depth_ingest:
      camera_positions: [2.25, 0.0, 0.96]                            # its camera_position,
      camera_rpys: [-1.5707963267948966, 0.0, 1.5707963267948966]    # camera_rpy,
      camera_intrinsics: [640, 480, 525.0, 525.0, 319.5, 239.5]      # camera_info (Kinect v1)
      min_range: 0.8             # m, as depth_ingest
      max_range: 4.0
    obstacles:                   # a point group this small is a flying pixel: the yielding
      min_points: 5              # reference must not follow it (ssm.min_points likewise)
    escape:                      # turn the reaction away from a fast person's path
      enabled: true
    ssm:                         # ISO/TS 15066: slow down, protective stop below S_p
      enabled: true              # measure T_r, T_s and S_s on your robot and set them
      evade_in_stop: false       # the standard's protective stop: to rest within stop_time
      reach_over: true           # an arm may reach on beyond where its body leaves the view
                                 # (docs/escape_and_ssm.md R1-R2; the cameras of unseen above)
    goal_position: [0.816, 0.656, 1.337]     # p0 of Experiment 1
    goal_orientation: [0.0, 0.0, 0.0, 1.0]
    realtime_priority: 50        # SCHED_FIFO for the loop (callbacks at 49); grant rtprio (limits.conf)

hsc_bridge:
  ros__parameters:
    rate_hz: 500.0
    local_address: 192.0.2.10    # 3. this PC on the robot network
    local_port: 50050
    robot_address: 192.0.2.20    # 3. the NX100 HSC task
    robot_port: 50051
    command_timeout: 0.010       # s
    robot_timeout: 0.050         # s
    key_file: ''                 # 4. e.g. /etc/dia10/hsc.key
    key_env: ''                  # 4. or e.g. DIA10_HSC_KEY
