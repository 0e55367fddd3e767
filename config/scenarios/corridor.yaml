# A 2.4 m wide corridor: the goal is 7 m down it, past low boxes, a waste bin and a chair standing
# against alternate walls, so the path has to weave. The corridor extends 1 m behind the start.
name: corridor
room: {size_m: [10.0, 2.4], wall_height_m: 2.6, center_m: [4.0, 0.0]}
robot: {x: 0.0, y: 0.0, yaw_deg: 0.0}
goal: {x: 7.0, y: 0.4}
obstacles:
  - {type: box, center: [2.2, -0.35, 0.15], size: [0.45, 0.35, 0.30], yaw_deg: 10}   # step stool
  - {type: cylinder, center: [3.6, 0.65], radius: 0.18, height: 0.5}                # waste bin
  - {type: chair, position: [5.0, -0.75], yaw_deg: 90}                              # chair by the wall
  - {type: box, center: [6.0, 0.6, 0.2], size: [0.5, 0.5, 0.4], yaw_deg: -5}       # cardboard box
  - {type: box, center: [8.6, -0.8, 0.45], size: [0.6, 0.6, 0.9], yaw_deg: 0}      # cabinet at the end
