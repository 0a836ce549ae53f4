# An apartment (10 m x 9 m, 90 m^2) entered from the south into a hallway that runs north to an
# open-plan living room with the kitchen at its east end; four rooms open off the hallway
# (tests/tasks/multi_room_apartment_b.yaml). Interior walls 0.1 m thick, doorways 0.9-1.0 m:
# - hallway, x 4.2-5.4, y 0-6 (1.1 m clear): the front door in the south wall; doors west to the
#   bathroom (y 1.0-1.9) and the bedroom (y 3.4-4.3), east to the nursery (y 1.5-2.4) and the
#   study (y 4.7-5.6), north to the living room (x 4.3-5.3);
# - living room and kitchen, x 0-10, y 6-9: fireplace on the west wall, sofa facing the tv on the
#   north wall across a coffee table, armchair, piano on the north wall; at the east end a dining table with two
#   chairs, the oven, the counter along the east wall and the refrigerator in the corner;
# - bedroom, x 0-4.2, y 2.8-6: bed with its head on the west wall, wardrobe, dresser, bedside cabinet;
# - bathroom, x 0-4.2, y 0-2.8: bathtub along the west wall, toilet, sink, washing machine;
# - nursery, x 5.4-10, y 0-3.6: crib in the south-east corner, rocking chair, cabinet, plant;
# - study, x 5.4-10, y 3.6-6: a desk standing free with its office chair, the bookshelf on the
#   east wall facing it across 1.3 m of floor, printer and filing cabinet on the south wall.
# None of the four rooms off the hallway can be seen from the living room.
# Units: metres and degrees; x east, y north, z up.
name: apartment_b
size: [10.0, 9.0]
wall_height: 2.5
floor_colour: [175, 150, 115]
wall_colour: [240, 236, 228]
walls:
  - {from: [4.2, 0.0], to: [4.2, 1.0], thickness: 0.1}    # hallway | bathroom, south of its door
  - {from: [4.2, 1.9], to: [4.2, 3.4], thickness: 0.1}    # hallway | bathroom and bedroom
  - {from: [4.2, 4.3], to: [4.2, 6.0], thickness: 0.1}    # hallway | bedroom, north of its door
  - {from: [5.4, 0.0], to: [5.4, 1.5], thickness: 0.1}    # hallway | nursery, south of its door
  - {from: [5.4, 2.4], to: [5.4, 4.7], thickness: 0.1}    # hallway | nursery and study
  - {from: [5.4, 5.6], to: [5.4, 6.0], thickness: 0.1}    # hallway | study, north of its door
  - {from: [0.0, 2.8], to: [4.2, 2.8], thickness: 0.1}    # bathroom | bedroom
  - {from: [5.4, 3.6], to: [10.0, 3.6], thickness: 0.1}   # nursery | study
  - {from: [0.0, 6.0], to: [4.3, 6.0], thickness: 0.1}    # bedroom | living room
  - {from: [5.3, 6.0], to: [10.0, 6.0], thickness: 0.1}   # study | living room
objects:
  # hallway
  - {label: door, shape: box, centre: [4.8, 0.03], size: [0.9, 0.06, 2.05], colour: [150, 110, 75]}
  - {label: coat rack, shape: cylinder, centre: [4.45, 0.35], radius: 0.15, height: 1.8, colour: [90, 70, 50]}
  # living room
  - {label: fireplace, shape: box, centre: [0.25, 7.7], size: [0.45, 1.4, 1.1], colour: [150, 80, 60]}
  - {label: sofa, shape: box, centre: [2.8, 6.52], size: [2.0, 0.9, 0.8], colour: [95, 110, 75]}
  - {label: coffee table, shape: box, centre: [2.8, 7.4], size: [1.0, 0.5, 0.42], colour: [100, 70, 45]}
  - {label: tv stand, shape: box, centre: [2.8, 8.78], size: [1.4, 0.4, 0.5], colour: [60, 50, 45]}
  - {label: tv monitor, shape: box, centre: [2.8, 8.92], size: [1.2, 0.08, 0.7], elevation: 0.5, colour: [20, 20, 25]}
  - {label: armchair, shape: box, centre: [1.3, 6.65], size: [0.8, 0.8, 0.85], yaw_deg: 30, colour: [140, 80, 60]}
  - {label: floor lamp, shape: cylinder, centre: [0.5, 6.35], radius: 0.15, height: 1.6, colour: [215, 200, 130]}
  - {label: piano, shape: box, centre: [5.7, 8.65], size: [1.5, 0.6, 1.2], colour: [35, 30, 30]}
  - {label: potted plant, shape: cylinder, centre: [0.35, 8.7], radius: 0.25, height: 1.1, colour: [45, 125, 55]}
  # kitchen (east end of the living room)
  - {label: dining table, shape: box, centre: [7.6, 7.2], size: [1.2, 0.8, 0.75], colour: [175, 140, 100]}
  - {label: chair, shape: box, centre: [6.55, 7.2], size: [0.45, 0.45, 0.9], colour: [120, 80, 50]}
  - {label: chair, shape: box, centre: [8.65, 7.2], size: [0.45, 0.45, 0.9], colour: [120, 80, 50]}
  - {label: oven, shape: box, centre: [8.2, 8.67], size: [0.6, 0.6, 0.9], colour: [60, 60, 65]}
  - {label: counter, shape: box, centre: [9.7, 7.05], size: [0.6, 1.9, 0.9], colour: [125, 105, 90]}
  - {label: refrigerator, shape: box, centre: [9.65, 8.6], size: [0.7, 0.7, 1.8], colour: [215, 220, 225]}
  # bedroom
  - {label: bed, shape: box, centre: [1.02, 4.4], size: [2.0, 1.6, 0.55], colour: [190, 200, 225]}
  - {label: bedside cabinet, shape: box, centre: [0.25, 5.55], size: [0.4, 0.4, 0.55], colour: [170, 130, 90]}
  - {label: wardrobe, shape: box, centre: [3.85, 5.3], size: [0.6, 1.2, 2.0], colour: [160, 120, 80]}
  - {label: dresser, shape: box, centre: [3.2, 3.1], size: [1.0, 0.45, 0.8], colour: [150, 110, 75]}
  # bathroom
  - {label: bathtub, shape: box, centre: [0.38, 0.88], size: [0.75, 1.7, 0.55], colour: [240, 240, 245]}
  - {label: toilet, shape: box, centre: [2.0, 2.42], size: [0.4, 0.65, 0.75], colour: [235, 235, 240]}
  - {label: sink, shape: box, centre: [3.0, 2.5], size: [0.6, 0.5, 0.85], colour: [225, 225, 230]}
  - {label: washing machine, shape: box, centre: [3.0, 0.33], size: [0.6, 0.6, 0.85], colour: [245, 245, 245]}
  # nursery
  - {label: crib, shape: box, centre: [9.4, 0.35], size: [1.2, 0.65, 0.9], colour: [230, 215, 180]}
  - {label: rocking chair, shape: box, centre: [7.0, 2.9], size: [0.6, 0.8, 0.9], yaw_deg: -20, colour: [150, 115, 80]}
  - {label: cabinet, shape: box, centre: [9.5, 3.3], size: [1.0, 0.45, 1.2], colour: [210, 200, 190]}
  - {label: potted plant, shape: cylinder, centre: [5.8, 0.35], radius: 0.22, height: 0.9, colour: [50, 135, 60]}
  # study
  - {label: desk, shape: box, centre: [8.0, 4.8], size: [1.4, 0.7, 0.75], yaw_deg: 90, colour: [160, 130, 95]}
  - {label: office chair, shape: cylinder, centre: [7.3, 4.8], radius: 0.28, height: 1.0, colour: [35, 35, 40]}
  - {label: bookshelf, shape: box, centre: [9.8, 4.8], size: [0.35, 1.6, 1.9], colour: [115, 80, 50]}
  - {label: filing cabinet, shape: box, centre: [6.75, 3.92], size: [0.5, 0.45, 1.3], colour: [150, 150, 155]}
  - {label: printer, shape: box, centre: [6.1, 3.95], size: [0.5, 0.5, 0.9], colour: [225, 225, 230]}
