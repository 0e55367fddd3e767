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
    max_depth_m: 6.0
    rectify: false

occupancy_node:
  ros__parameters:
    size_cells: [61, 61, 5]   # paper (N_x, N_y, N_z); read-only
    resolution_xy_m: 0.15     # paper cell size 0.15 x 0.15 x 0.30 m
    resolution_z_m: 0.30
    z_min_m: 0.05             # grid bottom above the floor: floor points only clear
    p_occupied: 0.7           # inverse sensor model, paper (after [8])
    p_free: 0.4
    logodds_limit: 10.0       # paper: L clamped to [-10, 10]
    max_range_m: 4.5

planner_node:
  ros__parameters:
    footprint_m: 0.60         # paper: robot approx. 60 x 60 cm
    p_walkable: 0.65
    cost_gain: 5.0
    max_turn_deg: 30.0
    turn_step_deg: 15.0
    step_m: 0.15              # one cell
    velocity_mps: 0.15        # paper: 1 cell/s
    goal_tolerance_m: 0.3
    max_planning_time_s: 0.5
    replan_rate_hz: 0.0       # 0: replan on every new grid

gaze_node:
  ros__parameters:
    strategy: active          # active | target | random
    window_start_s: 3.0       # paper Fig. 4: windows start at 3 s
    window_s: 3.0             # d in eq. 6
    uncertainty_threshold: 2.0  # TH_uncertain on H(x, y), bits
    gaze_period: 4            # paper: gaze every 4 iterations
    first_gaze_update: 3      # paper: first gaze at t = 3
    random_seed: 0
    target_height_m: 0.5

kobian_bridge:
  ros__parameters:
    driver: mock              # mock (simulated KOBIAN, cameras, room) | topics (real robot)
    scenario: ""              # empty: the installed config/scenarios/paper.yaml
    walk: false
    camera_rate_hz: 30.0
    lockstep: false
    neck_max_speed_dps: 90.0
    joint_names: [neck_yaw, neck_pitch]
