# The paper's experiment (Sec. "Robotic platform and experimental setup"): KOBIAN stands in a room
# looking forward (+x); the walk target is fixed 3 m ahead and 2 m to the left; common obstacles such
# as chairs stand in between, and some are low: with the head level (cameras 1.25 m high, ~47° vertical
# field of view) the floor is only seen from ~2.9 m on, so the footstool and the waste bin near the
# robot are outside the initial view.
name: paper
room: {size_m: [8.0, 8.0], wall_height_m: 2.5}
robot: {x: 0.0, y: 0.0, yaw_deg: 0.0}
goal: {x: 3.0, y: 2.0}
obstacles:
  # a chair on the straight line to the target, seat turned towards the robot (seen from the start)
  - {type: chair, position: [1.9, 1.0], yaw_deg: 200}
  # a low footstool 30 cm high, crossed by the straight robot->target line (not seen at the start)
  - {type: box, center: [1.05, 0.6, 0.15], size: [0.40, 0.35, 0.30], yaw_deg: 15}
  # a waste bin on the left, where a detour around the chair would go (not seen at the start)
  - {type: cylinder, center: [0.9, 1.5], radius: 0.17, height: 0.35}
  # a second chair near the target, facing the room
  - {type: chair, position: [2.1, 2.6], yaw_deg: -100}
  # a desk against the right wall and a bookshelf against the front wall
  - {type: box, center: [2.6, -3.3, 0.375], size: [1.2, 0.6, 0.75], yaw_deg: 0}
  - {type: box, center: [3.8, 0.6, 0.9], size: [0.35, 1.0, 1.8], yaw_deg: 0}
