# A cluttered office: the goal is 3.2 m ahead and 1.5 m to the right, behind a group of chairs,
# low boxes and bins; a desk, a cabinet and a plant pot stand around the room.
name: clutter
room: {size_m: [8.0, 8.0], wall_height_m: 2.5}
robot: {x: 0.0, y: 0.0, yaw_deg: 0.0}
goal: {x: 3.2, y: -1.5}
obstacles:
  - {type: chair, position: [1.3, -0.3], yaw_deg: 170}
  - {type: chair, position: [2.1, -1.0], yaw_deg: 120}
  - {type: chair, position: [1.5, 1.2], yaw_deg: -60}
  - {type: box, center: [0.95, -1.0, 0.125], size: [0.5, 0.4, 0.25], yaw_deg: 30}   # low box
  - {type: box, center: [2.6, -0.2, 0.15], size: [0.35, 0.35, 0.30], yaw_deg: 0}    # low box
  - {type: cylinder, center: [2.6, -2.4], radius: 0.15, height: 0.3}               # bin
  - {type: cylinder, center: [1.9, 0.35], radius: 0.2, height: 0.7}                # plant pot
  - {type: box, center: [3.7, 1.5, 0.9], size: [0.5, 1.2, 1.8], yaw_deg: 0}        # cabinet
  - {type: box, center: [-1.5, 2.6, 0.375], size: [1.4, 0.7, 0.75], yaw_deg: 0}    # desk
