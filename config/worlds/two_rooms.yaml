# A flat of two rooms (8 m x 4 m, 32 m^2) joined by one doorway, the smallest home in which a
# landmark is out of sight: the over-ROS exploration test (tests/tasks/two_rooms.yaml) drives from
# one room into the other in a few minutes of wall time. Interior wall 0.12 m thick:
# - living room, x 0-4: sofa on the west wall facing a tv on the partition, coffee table, armchair,
#   bookshelf on the south wall, floor lamp;
# - kitchen, x 4-8: refrigerator in the south-east corner, counter on the east wall north of it,
#   dining table with two chairs, a trash can;
# - doorway at y 2.2-3.2 (1.0 m), in the north half of the partition, so that nothing of the
#   kitchen's south half is in sight from the living room's.
# Units: metres and degrees; x east, y north, z up.
name: two_rooms
size: [8.0, 4.0]
wall_height: 2.5
floor_colour: [165, 140, 110]
wall_colour: [230, 228, 220]
walls:
  - {from: [4.0, 0.0], to: [4.0, 2.2], thickness: 0.12}    # living room | kitchen, south of the door
  - {from: [4.0, 3.2], to: [4.0, 4.0], thickness: 0.12}    # living room | kitchen, north of the door
objects:
  # living room
  - {label: sofa, shape: box, centre: [0.5, 1.3], size: [0.9, 1.8, 0.8], colour: [70, 95, 140]}
  - {label: coffee table, shape: box, centre: [1.6, 1.3], size: [0.5, 0.9, 0.42], colour: [95, 65, 40]}
  - {label: tv monitor, shape: box, centre: [3.88, 1.2], size: [0.08, 1.1, 0.65], elevation: 0.6, colour: [20, 20, 25]}
  - {label: armchair, shape: box, centre: [1.0, 3.3], size: [0.8, 0.8, 0.85], yaw_deg: -20, colour: [150, 70, 60]}
  - {label: bookshelf, shape: box, centre: [2.6, 0.2], size: [1.4, 0.35, 1.8], colour: [115, 80, 50]}
  - {label: floor lamp, shape: cylinder, centre: [3.6, 3.7], radius: 0.15, height: 1.6, colour: [220, 200, 130]}
  # kitchen
  - {label: refrigerator, shape: box, centre: [7.6, 0.45], size: [0.7, 0.7, 1.8], colour: [225, 225, 230]}
  - {label: counter, shape: box, centre: [7.7, 2.3], size: [0.6, 2.2, 0.9], colour: [120, 100, 85]}
  - {label: dining table, shape: box, centre: [5.6, 2.9], size: [1.2, 0.8, 0.75], colour: [110, 80, 50]}
  - {label: chair, shape: box, centre: [5.3, 3.6], size: [0.45, 0.45, 0.9], colour: [60, 120, 60]}
  - {label: chair, shape: box, centre: [5.9, 2.2], size: [0.45, 0.45, 0.9], yaw_deg: 10, colour: [60, 120, 60]}
  - {label: trash can, shape: cylinder, centre: [4.4, 0.35], radius: 0.2, height: 0.6, colour: [90, 90, 90]}
