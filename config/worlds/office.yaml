# An office (6 m x 5 m) split by a partition wall: two desks with office chairs, a filing cabinet,
# a whiteboard on the north wall, a printer and a door. The robot starts at the centre (3.0, 2.5)
# facing +x.
name: office
size: [6.0, 5.0]
wall_height: 2.7
floor_colour: [110, 115, 125]
wall_colour: [240, 240, 235]
walls:
  - {from: [3.0, 0.0], to: [3.0, 1.6], thickness: 0.12, colour: [205, 210, 215]}
objects:
  - {label: desk, shape: box, centre: [5.2, 3.8], size: [1.4, 0.7, 0.74], yaw_deg: 90, colour: [160, 130, 95]}
  - {label: office chair, shape: cylinder, centre: [4.4, 3.8], radius: 0.28, height: 1.0, colour: [35, 35, 40]}
  - {label: desk, shape: box, centre: [1.4, 0.5], size: [1.6, 0.7, 0.74], colour: [160, 130, 95]}
  - {label: office chair, shape: cylinder, centre: [1.4, 1.25], radius: 0.28, height: 1.0, colour: [35, 35, 40]}
  - {label: filing cabinet, shape: box, centre: [5.7, 0.4], size: [0.5, 0.6, 1.3], colour: [150, 150, 155]}
  - {label: whiteboard, shape: box, centre: [2.0, 4.97], size: [1.8, 0.06, 1.1], elevation: 0.9, colour: [250, 250, 250]}
  - {label: printer, shape: box, centre: [0.35, 3.6], size: [0.5, 0.6, 0.9], yaw_deg: 0, colour: [225, 225, 230]}
  - {label: door, shape: box, centre: [0.03, 2.2], size: [0.06, 0.9, 2.05], colour: [120, 85, 60]}
  - {label: trash can, shape: cylinder, centre: [3.4, 0.3], radius: 0.18, height: 0.5, colour: [70, 110, 70]}
