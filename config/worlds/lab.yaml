# A cluttered lab like the one of the paper (about 8 m x 6 m). The robot starts at the centre
# (4.0, 3.0) facing +x: the green chair is ahead and a little to the left, the red chair beyond it,
# the counter along the far (east) wall. Units: metres and degrees; x east, y north, z up.
name: lab
size: [8.0, 6.0]
wall_height: 2.5
floor_colour: [170, 160, 150]
wall_colour: [225, 225, 220]
walls:
  - {from: [4.0, 0.0], to: [4.0, 1.2], thickness: 0.1}      # a partition by the south wall
objects:
  - {label: green chair, shape: box, centre: [5.3, 3.7], size: [0.5, 0.5, 0.9], yaw_deg: 10, colour: [40, 150, 60]}
  - {label: red chair, shape: box, centre: [6.5, 4.1], size: [0.5, 0.5, 0.9], yaw_deg: -15, colour: [190, 40, 40]}
  - {label: box, shape: box, centre: [5.6, 1.9], size: [0.5, 0.4, 0.4], yaw_deg: 20, colour: [185, 145, 95]}
  - {label: counter, shape: box, centre: [7.6, 3.0], size: [0.6, 2.6, 0.9], colour: [120, 100, 85]}
  - {label: table, shape: box, centre: [2.0, 4.6], size: [1.4, 0.8, 0.75], colour: [110, 80, 50]}
  - {label: cabinet, shape: box, centre: [0.3, 2.6], size: [0.5, 1.2, 1.8], colour: [200, 200, 212]}
  - {label: shelf, shape: box, centre: [4.6, 5.78], size: [1.5, 0.4, 1.8], colour: [140, 110, 70]}
  - {label: trash can, shape: cylinder, centre: [1.0, 0.6], radius: 0.2, height: 0.6, colour: [90, 90, 90]}
  - {label: potted plant, shape: cylinder, centre: [7.5, 0.5], radius: 0.25, height: 1.0, colour: [50, 120, 40]}
  - {label: stool, shape: cylinder, centre: [2.8, 1.6], radius: 0.18, height: 0.6, colour: [60, 60, 160]}
  - {label: door, shape: box, centre: [0.03, 5.0], size: [0.06, 0.9, 2.0], colour: [130, 90, 60]}
  - {label: whiteboard, shape: box, centre: [2.0, 0.03], size: [1.6, 0.06, 1.0], elevation: 0.9, colour: [245, 245, 245]}
