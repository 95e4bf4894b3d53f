# Bag replay in shadow mode: bag_player -> depth_ingest -> cloud_filter -> controller, with
# the controller's commands published on shadow/commands, a topic nothing executes (the
# controller has no dry-run switch; its command topic is a parameter, set here). Record or
# watch them with `dia10-bag record /shadow/commands ...`.
#
#   dia10-bringup bag_replay          (replays bags/exp1_sim once, then every node stops)
#
# Joint states come from the bag: the self-filter and the controller see the arm as it was
# recorded, and the commands say what the controller would have done there.
# A ROS 2 params file; every value left out takes its schema default (config/dia10.yaml).

/**:
  ros__parameters:
    robot:
      urdf_file: package://dia10_avoidance/urdf/dia10.urdf
      base_frame: base_link
      tool_frame: tool0

bringup:
  ros__parameters:
    # bag_player last: it waits for the others' subscriptions, and when it has played the
    # bag once it exits, which stops the rest (bringup stops all when one node ends).
    nodes: [depth_ingest, cloud_filter, controller, bag_player]
    shutdown_timeout: 10.0

bag_player:
  ros__parameters:
    bag: package://dia10_avoidance/bags/exp1_sim    # simulated Experiment 1 (docs/bags.md)
    topics: [/camera/depth/image_raw, /camera/depth/camera_info, /joint_states]
    rate: 1.0
    loop: false
    restamp: false               # stamps stay as recorded: cloud_filter matches joint
                                 # states to clouds by stamp, both from the bag
    publish_clock: true          # the bag's time on /clock: the controller (use_sim_time)
                                 # ages each cloud from its recorded capture stamp
    wait_for_subscribers: 1      # every replayed topic has a subscriber, then play
    wait_timeout: 30.0           # s
    exit_when_done: true

depth_ingest:
  ros__parameters:
    camera_position: [2.25, 0.0, 0.96]                            # as recorded (sim_camera)
    camera_rpy: [-1.5707963267948966, 0.0, 1.5707963267948966]
    decimation: 2

cloud_filter:
  ros__parameters:
    padding: 0.05                # m, as config/sim_cell.yaml (Kinect noise on the arm)
    influence_range: 0.6
    voxel_size: 0.02

controller:
  ros__parameters:
    use_sim_time: true           # the bag's /clock: recorded stamps are not hours old
    goal_position: [0.816, 0.656, 1.337]     # p0 of Experiment 1
    goal_orientation: [0.0, 0.0, 0.0, 1.0]
    topics:
      command: shadow/commands   # shadow mode: recorded, not executed
