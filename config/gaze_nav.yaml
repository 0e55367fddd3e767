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

occupancy_node:
  ros__parameters:
    size_cells: [61, 61, 5]   # paper (N_x, N_y, N_z); read-only
    resolution_xy_m: 0.15     # paper cell size 0.15 x 0.15 x 0.30 m
    resolution_z_m: 0.30
    z_min_m: 0.05             # grid bottom above the floor: floor points only clear
    p_occupied: 0.7           # inverse sensor model, paper (after [8])
    p_free: 0.4
    logodds_limit: 10.0       # paper: L clamped to [-10, 10]
    max_range_m: 3.5          # longer rays are cut here and only clear (block matching reads the far floor
                              # too close: beyond 3.5 m it would land in the first layer as phantom obstacles)
    min_points_occupied: 3    # a cell is occupied when >= 3 of a scan's points fall in it (paper: 1, the max)
    transform_tolerance_s: 0.05  # read-only; a cloud whose pose is further outside the history is dropped
    transform_wait_s: 0.2     # read-only; a cloud ahead of its transforms waits this long (wall) for them
    max_pending_clouds: 5     # read-only; clouds waiting for their transforms at most
    iteration_period_s: 1.0   # read-only; one iteration (map published, plan, gaze) per 1 s of camera time

planner_node:
  ros__parameters:
    footprint_m: 0.60         # paper: robot approx. 60 x 60 cm
    footprint_model: disc     # disc (inscribed radius footprint_m / 2) | square (the paper's window)
    disc_margin_m: 0.13       # disc radius = footprint_m / 2 + this = the square footprint's circumscribed radius
    costmap_in_odom: true     # costmap on the odom-aligned lattice: head yaw does not change the blocked cells
    inflation_cost_scale: 1.0 # extra cost per metre just beyond the inscribed radius (0: the paper's cost)
    inflation_radius_m: 0.6   # no inflation cost farther than this from a lethal cell
    inflation_decay_m: 0.1    # e-folding distance of the inflation cost
    known_radius_m: 0.0       # walking: 0.3 = the path's first 0.3 m on cells seen free, else stop and look; 0: off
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
    strategy: active          # active | target | random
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

kobian_bridge:
  ros__parameters:
    driver: mock              # mock (simulated KOBIAN, cameras, room) | topics (real robot)
    scenario: ""              # empty: the installed config/scenarios/paper.yaml
    walk: false
    camera_rate_hz: 30.0      # paper: 30 Hz cameras; mock live: frames on the system clock, late ones dropped
    lockstep: false           # false: the mock runs in real time (system clock, /clock published);
                              # true: time advances only in step(dt) (experiment runner)
    noise_seed: 0             # mock image noise
    neck_max_speed_dps: 90.0  # per neck joint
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
