# neurodyn_nav parameters, keyed by node name (ros2 run ... --ros-args --params-file THIS).
# Defaults are the paper's (sections 4.1-4.3); every name, range and unit is in docs/ros.md.
# The headless runner (neurodyn-nav run --params THIS) reads the same file: the model constants
# of neural_field_planner, the gains of tracking_controller and the car of robot_simulator.
# Floats are written with a decimal point: ROS parameters are typed.

neural_field_planner:
  ros__parameters:
    # the network, eqn (6) (read-only: the network is built with them)
    headings: 24              # heading bins (24: 15 deg each)
    A: 10.0                   # passive decay rate
    mu: 1.0                   # lateral weight scale, w = mu / d
    r0: 2.0                   # connection radius [cells]
    E: 100.0                  # external input: +E at the target, -E at obstacles
    dt: 1.0                   # model time per network update (1: one hop per update)
    step_cells: 1.0           # arc length of one lattice motion [cells]
    heading_scale: 1.0        # length of one heading bin in state space [cells]
    log_domain: true          # ln(activity): no underflow far from the target
    settle_tol: 1.0e-6        # largest change of ln(activity) that counts as settled
    skip_tol: 1.0e-12         # smaller changes do not wake the neighbours
    # the world (read-only)
    robot_radius: 1.0         # [m] obstacle inflation: the clearance that covers the car's
                              # tracking error (it overshoots a 45 deg corner of the lattice path
                              # by about 1 m); the headless runner's default too, and a
                              # scenario's robot_radius overrides it (docs/closed_loop.md)
    planning_resolution: 1.0  # [m] the field's cell: a finer map is reduced conservatively
                              # (Nav2 Smac's downsample_costmap); 1.0 = the car below (l 1 m,
                              # phi_max 0.60 rad) at 24 headings, docs/planner.md decision 22;
                              # 0: plan at the map's own resolution (the paper)
    unknown_is_obstacle: true
    frame_id: map
    # the node
    update_rate: 20.0         # [Hz] planner cycles (read-only)
    updates_per_cycle: 1      # network updates per cycle
    spread_budget: 0.95       # while the activity has not reached the robot, updates fill this
                              # fraction of the time (0: updates_per_cycle only)
    horizon: 12               # [lattice steps] rollout published on plan
    goal_heading: true        # the goal's orientation counts (a zero quaternion: any heading)
    xy_goal_tolerance: 0.75   # [m] the robot this close to the goal has reached it (Nav2's name;
                              # the same value as scenario_driver's: test_ros_params.py)
    yaw_goal_tolerance: 0.7853981633974483  # [rad] and this close to its heading, if any
    odom_timeout: 0.5         # [s] older odometry: empty plan
    publish_activity_every: 10  # [cycles] activity landscape for RViz (0: never)
    status_period: 1.0        # [s] planner_status at least this often, and on every change
    required_movement_radius: 0.5  # [m] progress check (Nav2's): move this far ...
    movement_time_allowance: 10.0  # [s] ... within this long, or back up 1 m and replan
    # the pose (REP 105): odometry in frame_id is taken as it is; in odom_frame it is corrected
    # by the localization pose on pose_topic (the map -> odom it implies, until the next one)
    pose_source: odom         # odom: the odom topic (+ pose_topic) | tf: map -> odom_frame ->
                              # base_frame on /tf and /tf_static (odom and pose_topic unused)
    odom_frame: odom
    pose_topic: amcl_pose     # geometry_msgs/PoseWithCovarianceStamped in map ('' for none)
    pose_history: 2.0         # [s] odometry kept to look up a localization pose's stamp
    pose_tolerance: 0.1       # [s] a localization pose (or TF map -> odom) may be this far ahead
                              # of the odometry (it waits for it)
    hardware_id: ''           # the robot's name in /diagnostics ('': the namespace, or robot)
    footprint: ''             # Nav2's [[x, y], ...] in base_link: obstacles are inflated by
                              # its circumscribed radius instead of robot_radius ('': round)
    footprint_padding: 0.0    # [m]
    # the laser scan's obstacle layer (Nav2's obstacle layer: marks hits, clears along rays)
    scan_topic: scan          # sensor_msgs/LaserScan ('' for none)
    base_frame: base_link     # the robot's frame: the scan's (the sensor at the reference
                              # point) and, with pose_source tf, odom_frame's child
    obstacle_max_range: 5.0   # [m] readings up to this mark
    obstacle_min_range: 0.0   # [m]
    raytrace_max_range: 6.0   # [m] rays clear up to this
    raytrace_min_range: 0.0   # [m]
    marking: true
    clearing: true
    inf_is_valid: true        # +inf (no return) clears up to raytrace_max_range
    known_tolerance: 0.15     # [m] a hit this close to a map cell is the map's (0: Nav2's rule)
    goal_stream_window: 1.0   # [s] a goal_pose this soon after the last one and
    goal_stream_distance: 2.0 # [m] this close to it moves the goal (a target that walks)
    # Nav2's actions navigate_to_pose and compute_path_to_pose (docs/ros.md, "Nav2's interfaces")
    feedback_period: 0.2      # [s] NavigateToPose feedback at most this often
    unreachable_timeout: 2.0  # [s] unreachable this long: the goal is aborted (NO_VALID_PATH)
    navigation_timeout: 0.0   # [s] not reached within it: aborted (TIMEOUT; 0: never)
    path_budget: 5.0          # [s] compute time of a ComputePathToPose, then TIMEOUT
    autostart: true           # configure and activate at start (false: the lifecycle manager)

tracking_controller:
  ros__parameters:
    # eqns (8)-(19), section 4.2 (read-only)
    kind: neural              # neural (eqns 8, 14-19) | conventional (eqns 8-13)
    a1: -5.0                  # [1/m^3]
    a2: -9.0                  # [1/m^2]
    a3: -5.0                  # [1/m]
    A1: 10.0                  # [1/s] decay of v1
    k1: 0.5                   # [1/s] (used by the literal and input_scaled readings)
    A2: 10.0                  # [1/s] decay of v2
    k2: 0.5                   # [1/s]
    v_d: 1.0                  # [m/s] desired linear velocity
    gain_reading: unit_dc     # unit_dc | literal | input_scaled (docs/tracking.md)
    beta1_reading: derived    # derived | literal
    end_lateral_tolerance: 0.5  # [m] largest |e1| at which the end of the plan counts as reached
    end_margin: 0.05          # [m]
    cusp_margin: 0.05         # [m]
    allow_reverse: true
    search_ahead: 3.0         # [m]
    search_behind: 1.0        # [m]
    cos_min: 0.1
    heading_guard: true
    steer_taper: 10.0         # [1/s]
    replan_blend: 1.0         # [m]
    # the car: the same values as robot_simulator's (read-only)
    wheelbase: 1.0            # [m] l
    v_max: 1.0                # [m/s]
    phi_max: 0.5976404123945914   # [rad] atan(2.6 l 2 pi / 24): 2.6 x the lattice's turn
    phi_rate_max: 2.0         # [rad/s]
    # the node
    rate: 50.0                # [Hz] (read-only)
    frame_id: map
    odom_timeout: 0.5         # [s] older odometry: zero Twist
    plan_timeout: 1.0         # [s] older plan: zero Twist
    stop_hold: 1.0            # [s] zero Twist repeated this long after a stop, then silence
    publish_stamped: false    # cmd_vel as TwistStamped (Jazzy's ros2_controllers; read-only)
    # the pose (REP 105): odometry in frame_id is taken as it is; in odom_frame it is corrected
    # by the localization pose on pose_topic (the map -> odom it implies, until the next one)
    pose_source: odom         # odom: the odom topic (+ pose_topic) | tf: map -> odom_frame ->
                              # base_frame on /tf and /tf_static (odom and pose_topic unused)
    odom_frame: odom
    base_frame: base_link     # the robot's frame (with pose_source tf: odom_frame's child)
    pose_topic: amcl_pose     # geometry_msgs/PoseWithCovarianceStamped in map ('' for none)
    pose_history: 2.0         # [s] odometry kept to look up a localization pose's stamp
    pose_tolerance: 0.1       # [s] a localization pose (or TF map -> odom) may be this far ahead
                              # of the odometry (it waits for it)
    autostart: true           # configure and activate at start (false: the lifecycle manager)

robot_simulator:
  ros__parameters:
    # the car (read-only)
    wheelbase: 1.0            # [m]
    v_max: 1.0                # [m/s]
    phi_max: 0.5976404123945914   # [rad]
    phi_rate_max: 2.0         # [rad/s]
    # the node
    rate: 100.0               # [Hz] integration and odometry (read-only)
    cmd_vel_timeout: 0.5      # [s] older cmd_vel: the robot stops
    frame_id: map
    child_frame_id: base_link
    start_x: 0.0              # [m] pose before the first initialpose
    start_y: 0.0              # [m]
    start_yaw: 0.0            # [rad]
    stop_on_collision: true
    # time: with publish_clock the simulator makes the simulated time and publishes /clock
    # (every other node then runs with use_sim_time: true)
    publish_clock: false
    real_time_factor: 1.0     # simulated seconds per wall second, with publish_clock
    # frames (REP 105): odometry in map is the truth; in odom it starts at the offset and drifts,
    # and localization_rate publishes the true map pose as a localizer would
    map_frame: map
    odom_frame: odom          # frame_id is map_frame or this (then odometry drifts in it)
    odom_offset_x: 0.0        # [m] the odom frame in map, at the start and at each placement
    odom_offset_y: 0.0        # [m]
    odom_offset_yaw: 0.0      # [rad]
    odom_drift_scale: 0.0     # relative error of the distance travelled
    odom_drift_yaw: 0.0       # [rad/m] heading error per metre
    localization_rate: 0.0    # [Hz] (0: no localization pose)
    localization_topic: amcl_pose
    # TF (tf2_msgs/TFMessage on /tf), with every odometry message and at its stamp:
    # odom_frame -> child_frame_id (the odometry pose) and map_frame -> odom_frame (true pose *
    # inverse(odometry pose), the correction of a perfect localizer; the identity when frame_id
    # is map_frame), so the tree is always map -> odom -> base_link
    publish_tf: true
    footprint: ''             # Nav2's [[x, y], ...] in base_link: the collision test covers
                              # the rectangle ('': the reference point only)
    footprint_padding: 0.0    # [m]
    # the simulated lidar (sensor_msgs/LaserScan on scan, in child_frame_id)
    publish_scan: true
    scan_range_min: 0.1       # [m]
    scan_range_max: 12.0      # [m]
    scan_angle_min: -3.141592653589793   # [rad]
    scan_angle_max: 3.12413936106985     # [rad] 360 beams 1 degree apart
    scan_beams: 360
    scan_noise_std: 0.0       # [m]
    scan_rate: 10.0           # [Hz]
    autostart: true           # configure and activate at start (false: the lifecycle manager)

scenario_driver:
  ros__parameters:
    scenario_file: ''         # or the first command-line argument
    timeout: 600.0            # [s]
    xy_goal_tolerance: 0.75   # [m] reached: within this of the goal position (the planner's)
    yaw_goal_tolerance: 0.7853981633974483  # [rad] and this of its heading (the planner's)
    start_tolerance: 0.5      # [m]
    resend_period: 1.0        # [s] initialpose / goal again while not taken
    start_delay: 1.0          # [s] before placing the robot (discovery)
    frame_id: map
    footprint: ''             # as robot_simulator's: the collision the driver judges
    footprint_padding: 0.0    # [m]
    motion_rate: 10.0         # [Hz] a scenario's moving boxes (obstacles) and goal (goal_pose)
    motion_lookahead: 0.0     # [s] each moving box also over where it goes within this
    # the pose (REP 105): odometry in frame_id is taken as it is; in odom_frame it is corrected
    # by the localization pose on pose_topic (the map -> odom it implies, until the next one)
    pose_source: odom         # odom: the odom topic (+ pose_topic) | tf: map -> odom_frame ->
                              # base_frame on /tf and /tf_static (odom and pose_topic unused)
    odom_frame: odom
    base_frame: base_link     # the robot's frame (with pose_source tf: odom_frame's child)
    pose_topic: amcl_pose     # geometry_msgs/PoseWithCovarianceStamped in map ('' for none)
    pose_history: 2.0         # [s] odometry kept to look up a localization pose's stamp
    pose_tolerance: 0.1       # [s] a localization pose (or TF map -> odom) may be this far ahead
                              # of the odometry (it waits for it)

lifecycle_manager:
  ros__parameters:
    # brings the managed nodes up in order and watches them (Nav2's nav2_lifecycle_manager)
    node_names: [robot_simulator, tracking_controller, neural_field_planner]
    autostart: true           # bring them up at start
    heartbeat_period: 0.25    # [s] each node is asked for its state this often
    bond_timeout: 2.0         # [s] a node that has not answered within this is down

obstacle_server:
  ros__parameters:
    # the dynamic layer's long-lived owner (as map_server owns the map); `obstacles` is its client
    map_file: ''              # a map_server YAML: served on map too ('': the map topic's grid)
    frame_id: map
