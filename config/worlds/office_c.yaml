# An office floor (12 m x 8 m, 96 m^2): a corridor from east to west with two offices and a
# meeting room to its south and a kitchenette and a lounge to its north
# (tests/tasks/multi_room_office_c.yaml). Partitions 0.15 m thick, doorways 0.9-1.0 m:
# - corridor, x 0-12, y 3.5-4.9 (1.25 m clear): the entrance door at its east end; doors to
#   office A (x 2.8-3.7), office B (x 4.6-5.5) and the meeting room (x 8.6-9.6) on the south side,
#   the kitchenette (x 1.3-2.2) and the lounge (x 6.7-7.7) on the north side;
# - office A, x 0-4, y 0-3.5: desk and office chair on the east wall, bookshelf on the west
#   wall, armchair on the south wall, plant;
# - office B, x 4-8, y 0-3.5: desk and office chair, filing cabinet, cabinet, plant;
# - meeting room, x 8-12, y 0-3.5: a conference table with four chairs, the whiteboard on the
#   east wall, a tv monitor on the west wall;
# - kitchenette, x 0-4.5, y 4.9-8: refrigerator in the north-west corner, counter along the north
#   wall, a dining table with two chairs, trash can;
# - lounge, x 4.5-12, y 4.9-8: sofa on the north wall with a coffee table, vending machine,
#   printer and a cabinet in the copy corner, two plants.
# From office A none of the other rooms can be seen, nor the corridor's far end.
# Units: metres and degrees; x east, y north, z up.
name: office_c
size: [12.0, 8.0]
wall_height: 2.8
floor_colour: [115, 120, 130]
wall_colour: [238, 238, 232]
walls:
  - {from: [0.0, 3.5], to: [2.8, 3.5], thickness: 0.15, colour: [205, 210, 215]}    # office A | corridor
  - {from: [3.7, 3.5], to: [4.6, 3.5], thickness: 0.15, colour: [205, 210, 215]}    # offices A, B | corridor
  - {from: [5.5, 3.5], to: [8.6, 3.5], thickness: 0.15, colour: [205, 210, 215]}    # office B, meeting | corridor
  - {from: [9.6, 3.5], to: [12.0, 3.5], thickness: 0.15, colour: [205, 210, 215]}   # meeting room | corridor
  - {from: [4.0, 0.0], to: [4.0, 3.5], thickness: 0.15, colour: [205, 210, 215]}    # office A | office B
  - {from: [8.0, 0.0], to: [8.0, 3.5], thickness: 0.15, colour: [205, 210, 215]}    # office B | meeting room
  - {from: [0.0, 4.9], to: [1.3, 4.9], thickness: 0.15, colour: [205, 210, 215]}    # corridor | kitchenette
  - {from: [2.2, 4.9], to: [6.7, 4.9], thickness: 0.15, colour: [205, 210, 215]}    # corridor | kitchenette, lounge
  - {from: [7.7, 4.9], to: [12.0, 4.9], thickness: 0.15, colour: [205, 210, 215]}   # corridor | lounge
  - {from: [4.5, 4.9], to: [4.5, 8.0], thickness: 0.15, colour: [205, 210, 215]}    # kitchenette | lounge
objects:
  # corridor
  - {label: door, shape: box, centre: [11.97, 4.2], size: [0.06, 0.9, 2.05], colour: [120, 85, 60]}
  # office A
  - {label: desk, shape: box, centre: [3.55, 1.4], size: [1.4, 0.7, 0.74], yaw_deg: 90, colour: [160, 130, 95]}
  - {label: office chair, shape: cylinder, centre: [2.85, 1.4], radius: 0.28, height: 1.0, colour: [35, 35, 40]}
  - {label: bookshelf, shape: box, centre: [0.2, 1.7], size: [0.35, 1.6, 1.9], colour: [115, 80, 50]}
  - {label: armchair, shape: box, centre: [1.5, 0.45], size: [0.8, 0.8, 0.85], colour: [140, 80, 60]}
  - {label: potted plant, shape: cylinder, centre: [0.3, 0.3], radius: 0.22, height: 1.0, colour: [45, 125, 55]}
  # office B
  - {label: desk, shape: box, centre: [6.0, 0.4], size: [1.6, 0.7, 0.74], colour: [160, 130, 95]}
  - {label: office chair, shape: cylinder, centre: [6.0, 1.15], radius: 0.28, height: 1.0, colour: [35, 35, 40]}
  - {label: filing cabinet, shape: box, centre: [7.6, 0.35], size: [0.5, 0.6, 1.3], colour: [150, 150, 155]}
  - {label: cabinet, shape: box, centre: [4.35, 1.8], size: [0.5, 1.2, 1.8], colour: [200, 200, 212]}
  - {label: potted plant, shape: cylinder, centre: [7.6, 3.05], radius: 0.22, height: 1.0, colour: [50, 130, 55]}
  # meeting room
  - {label: conference table, shape: box, centre: [9.6, 1.2], size: [1.6, 0.9, 0.75], colour: [110, 80, 50]}
  - {label: chair, shape: box, centre: [9.2, 0.3], size: [0.45, 0.45, 0.9], colour: [40, 40, 45]}
  - {label: chair, shape: box, centre: [10.0, 0.3], size: [0.45, 0.45, 0.9], colour: [40, 40, 45]}
  - {label: chair, shape: box, centre: [9.2, 2.1], size: [0.45, 0.45, 0.9], colour: [40, 40, 45]}
  - {label: chair, shape: box, centre: [10.0, 2.1], size: [0.45, 0.45, 0.9], colour: [40, 40, 45]}
  - {label: whiteboard, shape: box, centre: [11.95, 1.6], size: [0.06, 1.8, 1.1], elevation: 0.9, colour: [250, 250, 250]}
  - {label: tv monitor, shape: box, centre: [8.12, 1.2], size: [0.08, 1.2, 0.7], elevation: 1.0, colour: [20, 20, 25]}
  # kitchenette
  - {label: refrigerator, shape: box, centre: [0.38, 7.6], size: [0.7, 0.7, 1.8], colour: [215, 220, 225]}
  - {label: counter, shape: box, centre: [2.2, 7.7], size: [2.4, 0.6, 0.9], colour: [125, 105, 90]}
  - {label: dining table, shape: box, centre: [3.0, 6.1], size: [1.2, 0.8, 0.75], colour: [175, 140, 100]}
  - {label: chair, shape: box, centre: [2.15, 6.1], size: [0.45, 0.45, 0.9], colour: [120, 80, 50]}
  - {label: chair, shape: box, centre: [3.85, 6.1], size: [0.45, 0.45, 0.9], colour: [120, 80, 50]}
  - {label: trash can, shape: cylinder, centre: [4.15, 7.7], radius: 0.18, height: 0.6, colour: [90, 90, 90]}
  # lounge
  - {label: sofa, shape: box, centre: [9.5, 7.5], size: [2.0, 0.9, 0.8], colour: [70, 90, 140]}
  - {label: coffee table, shape: box, centre: [9.5, 6.4], size: [1.0, 0.55, 0.42], colour: [90, 60, 40]}
  - {label: vending machine, shape: box, centre: [11.6, 5.5], size: [0.75, 0.8, 1.8], colour: [180, 40, 40]}
  - {label: printer, shape: box, centre: [5.8, 7.6], size: [0.6, 0.6, 1.0], colour: [225, 225, 230]}
  - {label: cabinet, shape: box, centre: [6.65, 7.72], size: [0.9, 0.5, 0.9], colour: [200, 200, 212]}
  - {label: potted plant, shape: cylinder, centre: [11.65, 7.65], radius: 0.25, height: 1.1, colour: [40, 120, 50]}
  - {label: potted plant, shape: cylinder, centre: [4.85, 5.3], radius: 0.22, height: 1.0, colour: [50, 135, 60]}
