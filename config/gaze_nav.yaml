# gaze_nav default parameters (paper values where the paper names them).
# Keys: executable name = node name. Every parameter is declared in its node with a description and
# a range; `ros2 param describe <node> <name>` shows them. Shared values live under /** once.

/**:
  ros__parameters:
    # Frames (REP-105). The grid frame is the egocentric gaze_grid of the paper.
    odom_frame: odom
    base_frame: base_footprint
    head_frame: camera_left_optical_frame
    grid_frame: gaze_grid
    # Neck joint limits: used by the bridge (clamping) and by the random-gaze baseline.
    neck_yaw_limits_deg: [-60.0, 60.0]
    neck_pitch_limits_deg: [-20.0, 50.0]  # positive = looking down (REP-103 pitch about y)
    # The robot's own body in base_footprint, 7 numbers per box: cx cy cz sx sy sz [m] yaw [deg]. The mock
    # renders it; occupancy_node removes it from clouds (self_filter). KOBIAN: torso, legs, feet, arms.
    body_boxes: [0.0, 0.0, 0.85, 0.25, 0.36, 0.50, 0.0,
                 0.0, 0.10, 0.325, 0.12, 0.12, 0.55, 0.0,
                 0.0, -0.10, 0.325, 0.12, 0.12, 0.55, 0.0,
                 0.05, 0.10, 0.03, 0.24, 0.11, 0.06, 0.0,
                 0.05, -0.10, 0.03, 0.24, 0.11, 0.06, 0.0,
                 0.0, 0.24, 0.75, 0.09, 0.09, 0.60, 0.0,
                 0.0, -0.24, 0.75, 0.09, 0.09, 0.60, 0.0]
    # The map's inverse sensor model: the occupancy node integrates with it, the info_gain gaze predicts with it.
    p_occupied: 0.7           # inverse sensor model, paper (after [8])
    p_free: 0.4
    logodds_limit: 10.0       # paper: L clamped to [-10, 10]
    max_range_m: 3.5          # longer rays are cut here and only clear (block matching reads the far floor
                              # too close: beyond 3.5 m it would land in the first layer as phantom obstacles)
    # The robot's footprint: the planner dilates the map by it, the info_gain gaze weighs its swept cells.
    footprint_m: 0.60         # paper: robot approx. 60 x 60 cm

stereo_node:
  ros__parameters:
    algorithm: bm             # bm (paper: OpenCV block matching) | sgbm
    num_disparities: 64       # multiple of 16
    block_size: 15            # odd
    min_disparity: 0
    uniqueness_ratio: 10
    texture_threshold: 10
    speckle_window_size: 100
    speckle_range: 4
    prefilter_cap: 31
    min_depth_m: 0.3
    max_depth_m: 6.0          # must exceed min_depth_m
    max_disparity_jump_px: 1.5  # drop pixels beside occluding edges (block matching's foreground fattening)
    rectify: false            # read-only; true: subscribe image_raw, rectify with CameraInfo K, D, R, P
    vertical_alignment: true  # measure and remove the pair's residual vertical misalignment (a slightly wrong calibration)
    alignment_period: 15      # ... on the first pair, then every 15th from the 7th (twice a second at 30 Hz, between iteration ends)

occupancy_node:
  ros__parameters:
    size_cells: [61, 61, 5]   # paper (N_x, N_y, N_z); read-only
    resolution_xy_m: 0.15     # paper cell size 0.15 x 0.15 x 0.30 m
    resolution_z_m: 0.30
    z_min_m: 0.05             # grid bottom above the floor: floor points only clear
    # p_occupied, p_free, logodds_limit, max_range_m: shared (/**), the gaze predicts views with them
    min_points_occupied: 3    # a cell is occupied when >= 3 of a scan's points fall in it (paper: 1, the max)
    range_sigma_per_m2: 0.008 # range noise per squared metre [1/m]: stereo disparity noise / (f B), 0.15 px / 18 px m
    height_sigmas: 2.0        # a point marks its cell occupied only >= 2 sigma of its height above the grid bottom
    transform_tolerance_s: 0.05  # read-only; a cloud whose pose is further outside the history is dropped
    transform_wait_s: 0.2     # read-only; a cloud ahead of its transforms waits this long (wall) for them
    max_pending_clouds: 5     # read-only; clouds waiting for their transforms at most
    iteration_period_s: 1.0   # read-only; one iteration (map published, plan, gaze) per 1 s of camera time
    self_filter: true         # read-only; the robot's own body (body_boxes + body_margin_m) is removed from clouds
    body_margin_m: 0.05

planner_node:
  ros__parameters:
    # footprint_m: shared (/**), the gaze weighs the swept footprint with it
    footprint_model: oriented # oriented (the square at each step's heading) | disc (radius footprint_m / 2 + margin) | square (the paper's window)
    footprint_margin_m: 0.075 # the oriented square's half-side = footprint_m / 2 + this (half a cell)
    costmap_in_odom: true     # costmap on the odom-aligned lattice: head yaw does not change the blocked cells
    inflation_cost_scale: 1.0 # extra cost per metre just beyond the inscribed radius (0: the paper's cost)
    inflation_radius_m: 0.6   # no inflation cost farther than this from a lethal cell
    inflation_decay_m: 0.1    # e-folding distance of the inflation cost
    known_radius_m: 0.3       # the path's first 0.3 m on cells seen free, else hold it, stop and look; 0: off (paper)
    known_start_radius_m: 0.58 # unseen space this near the walk's start counts as free (one step + the disc reach)
    known_free_p: 0.5         # top view below this = seen free (never observed, the prior 0.5, is not)
    goal_search_radius_m: 1.0 # a blocked / unreachable goal moves to the nearest reachable walkable cell this near
    p_walkable: 0.65          # > 0.5: unknown (prior 0.5) stays walkable; < 0.7: seen once occupied blocks
    cost_gain: 5.0            # motion cost = sum over crossed cells of length_m * exp(cost_gain * p)
    max_turn_deg: 30.0
    turn_step_deg: 15.0       # also the heading resolution; must divide 360
    step_m: 0.15              # one cell
    velocity_mps: 0.15        # paper: 1 cell/s
    turn_rate_dps: 30.0       # turning on the spot: one max_turn_deg per 1 s step
    goal_tolerance_m: 0.3
    max_planning_time_s: 2.0  # CPU-time budget of one plan (mapped rooms take ~10 ms)
    max_expansions: 200000
    turn_cost_per_rad: 0.05   # small: prefers fewer/smaller turns among equally long paths
    replan_rate_hz: 0.0       # 0: replan on every new grid
    transform_wait_s: 1.0     # a grid waits this long for its odom -> gaze_grid transform

gaze_node:
  ros__parameters:
    strategy: active          # active | target | random | info_gain
    window_start_s: 3.0       # paper Fig. 4: windows start at 3 s
    window_s: 3.0             # d in eq. 6: 3 cells at 1 cell/s, shorter than the 0.60 m footprint
    uncertainty_threshold: 2.0  # TH_uncertain on H(x, y), bits (max n_z = 5): 0.4 bit per cell
    region_level: 0.5         # Fig. 5 height: regions of h >= 0.5 max h, gaze at the largest's centre
    gaze_period: 4            # paper: gaze every 4 iterations (published maps)
    first_gaze_update: 3      # paper: first gaze at iteration t = 3
    random_seed: 0            # random baseline (read-only)
    target_height_m: 0.5      # gaze height over the goal (target strategy, active fallback)
    random_distance_m: 2.0    # random baseline: point this far from the head along the drawn direction
    wait_for_plan: true       # decide on the path planned on the same iteration's map
    transform_wait_s: 1.0     # read-only; an iteration's voxels wait this long for odom -> gaze_grid
    recovery_max_tries: 6     # no path: this many recovery tries (gaze / turn request), then 'goal unreachable'
    recovery_radius_m: 3.0    # blocking cells searched this far from the robot (stereo maps up to ~3.5 m)
    recovery_spacing_m: 0.6   # skip blocking cells this close to a point already looked at: the gaze sweeps
    recovery_occupied_p: 0.65 # top view at or above this blocks (the planner's p_walkable)
    # info_gain (beyond the paper): the view of largest expected entropy reduction along the swept path
    camera_hfov_deg: 60.0     # the mock camera's field of view (320 x 240 px, 60 deg across); also the recovery's
    camera_vfov_deg: 46.83
    info_gain_ray_spacing_deg: 2.0  # predicted rays 12 cm apart at 3.5 m (a cell is 15 cm)
    info_gain_scans: 5        # scans a held view integrates (one iteration at 5 Hz)
    info_gain_horizon_s: 10.0 # a swept cell reached in t s weighs exp(-t / 10 s)
    info_gain_travel_cost: 0.5  # bit per radian of neck travel (pan + tilt)
    info_gain_min_gain: 0.1   # below this best expected gain [bit] the gaze goes to the goal
    info_gain_pan_steps: 13   # 10 deg apart over the 120 deg pan range
    info_gain_tilt_steps: 8   # 10 deg apart over the 70 deg tilt range
    info_gain_unknown_occupancy: -1.0  # never-observed cells block rays as often as observed ones are occupied

kobian_bridge:
  ros__parameters:
    driver: mock              # mock (simulated KOBIAN, cameras, room) | topics (real robot)
    scenario: ""              # empty: the installed config/scenarios/paper.yaml
    walk: false
    path_change_tolerance_m: 0.10  # walking: a replan within 10 cm of the walked path (3 s ahead) changes nothing
    path_compare_horizon_s: 3.0
    camera_rate_hz: 30.0      # paper: 30 Hz cameras; mock live: frames on the system clock, late ones dropped
    lockstep: false           # false: the mock runs in real time (system clock, /clock published);
                              # true: time advances only in step(dt) (experiment runner)
    noise_seed: 0             # mock image noise
    mock_render_body: false   # mock: the cameras see the robot's own body (body_boxes under /**)
    neck_max_speed_dps: 90.0  # per neck joint
    neck_max_accel_dps2: 360.0  # per neck joint: full speed in 0.25 s; smooth trajectories within both limits
    # head geometry (KOBIAN-like; cameras 1.25 m above the floor with the neck level)
    neck_x_m: 0.0
    neck_height_m: 1.15
    camera_forward_m: 0.08
    camera_up_m: 0.10
    baseline_m: 0.065         # human-like stereo baseline
    joint_names: [neck_yaw, neck_pitch]
    right_camera_frame: camera_right_optical_frame
    # topics driver (real robot): where the neck command and the walk path go, where the state comes from
    neck_command_topic: /kobian/neck_controller/joint_trajectory
    robot_joint_states_topic: /kobian/joint_states
    robot_odom_topic: /kobian/odom
    walk_path_topic: /kobian/walk_path
    robot_stereo_prefix: /kobian/stereo  # the robot's stereo set, relayed to /stereo/... after its transforms
    stamp_tolerance_s: 0.025  # an image is used only with joint states / odometry this close around its stamp
