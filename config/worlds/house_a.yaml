# A one-storey house (11 m x 8 m, 88 m^2) of five rooms off a hallway, for landmarks in other
# rooms (tests/tasks/multi_room_house_a.yaml). Interior walls 0.12 m thick, doorways 0.9-1.0 m:
# - living room, x 0-6.5, y 0-3.6: tv on the west wall, coffee table, sofa facing it, armchair,
#   bookshelf on the south wall, piano on the north wall; door north to the hallway at x 3.4-4.3;
# - hallway, x 0-6.5, y 3.6-4.8 (1.1 m clear): a bench and a plant at its west end; doors to the
#   bedroom (x 1.2-2.1), the bathroom (x 5.0-5.9) and, at its east end, the kitchen (y 3.75-4.65);
# - bedroom, x 0-4.4, y 4.8-8: bed against the north wall, wardrobe on the west wall (a metre of
#   floor between them), dresser, bedside cabinet, mirror;
# - bathroom, x 4.4-6.5, y 4.8-8: bathtub on the north wall, sink and toilet facing each other
#   across a 0.8 m gap, towel rail;
# - kitchen, x 6.5-11, y 0-4.8: refrigerator in the south-east corner, counter on the east wall
#   north of it, oven, a base cabinet and the washing machine on the south wall, a tall cabinet,
#   two stools; door north to the dining room at x 7.0-8.0;
# - dining room, x 6.5-11, y 4.8-8: dining table with four chairs, sideboard, plant.
# The kitchen, bedroom, bathroom and dining room cannot be seen from the living room.
# Units: metres and degrees; x east, y north, z up.
name: house_a
size: [11.0, 8.0]
wall_height: 2.6
floor_colour: [160, 130, 100]
wall_colour: [235, 230, 220]
walls:
  - {from: [0.0, 3.6], to: [3.4, 3.6], thickness: 0.12}    # living room | hallway, west of its door
  - {from: [4.3, 3.6], to: [6.5, 3.6], thickness: 0.12}    # living room | hallway, east of its door
  - {from: [6.5, 0.0], to: [6.5, 3.75], thickness: 0.12}   # living room | kitchen
  - {from: [6.5, 4.65], to: [6.5, 8.0], thickness: 0.12}   # bathroom | dining room (kitchen door below)
  - {from: [0.0, 4.8], to: [1.2, 4.8], thickness: 0.12}    # hallway | bedroom, west of its door
  - {from: [2.1, 4.8], to: [5.0, 4.8], thickness: 0.12}    # hallway | bedroom and bathroom
  - {from: [5.9, 4.8], to: [6.5, 4.8], thickness: 0.12}    # hallway | bathroom, east of its door
  - {from: [4.4, 4.8], to: [4.4, 8.0], thickness: 0.12}    # bedroom | bathroom
  - {from: [6.5, 4.8], to: [7.0, 4.8], thickness: 0.12}    # kitchen | dining room, west of its door
  - {from: [8.0, 4.8], to: [11.0, 4.8], thickness: 0.12}   # kitchen | dining room, east of its door
objects:
  # living room
  - {label: tv stand, shape: box, centre: [0.25, 1.6], size: [0.4, 1.6, 0.5], colour: [70, 55, 45]}
  - {label: tv monitor, shape: box, centre: [0.12, 1.6], size: [0.08, 1.2, 0.7], elevation: 0.5, colour: [20, 20, 25]}
  - {label: coffee table, shape: box, centre: [1.55, 1.6], size: [0.55, 1.0, 0.42], colour: [95, 65, 40]}
  - {label: sofa, shape: box, centre: [2.75, 1.6], size: [0.9, 2.0, 0.8], colour: [70, 95, 140]}
  - {label: armchair, shape: box, centre: [1.0, 0.6], size: [0.8, 0.8, 0.85], yaw_deg: 30, colour: [150, 70, 60]}
  - {label: floor lamp, shape: cylinder, centre: [0.3, 3.2], radius: 0.15, height: 1.6, colour: [220, 200, 130]}
  - {label: side table, shape: cylinder, centre: [2.75, 3.15], radius: 0.22, height: 0.55, colour: [190, 180, 160]}
  - {label: bookshelf, shape: box, centre: [4.7, 0.2], size: [1.6, 0.35, 1.9], colour: [115, 80, 50]}
  - {label: piano, shape: box, centre: [5.55, 3.2], size: [1.5, 0.6, 1.2], colour: [30, 25, 25]}
  - {label: potted plant, shape: cylinder, centre: [6.15, 0.35], radius: 0.25, height: 1.1, colour: [45, 125, 55]}
  # hallway
  - {label: bench, shape: box, centre: [0.5, 3.85], size: [0.8, 0.3, 0.45], colour: [140, 105, 70]}
  - {label: potted plant, shape: cylinder, centre: [0.26, 4.5], radius: 0.18, height: 0.9, colour: [50, 135, 60]}
  # bedroom
  - {label: bed, shape: box, centre: [2.5, 6.98], size: [1.6, 2.0, 0.55], colour: [200, 190, 225]}
  - {label: wardrobe, shape: box, centre: [0.33, 6.6], size: [0.6, 1.6, 2.0], colour: [160, 120, 80]}
  - {label: bedside cabinet, shape: box, centre: [3.65, 7.75], size: [0.45, 0.4, 0.55], colour: [170, 130, 90]}
  - {label: dresser, shape: box, centre: [4.08, 5.55], size: [0.45, 1.0, 0.8], colour: [150, 110, 75]}
  - {label: mirror, shape: box, centre: [4.31, 7.0], size: [0.05, 0.6, 0.9], elevation: 0.8, colour: [200, 215, 225]}
  # bathroom
  - {label: bathtub, shape: box, centre: [5.45, 7.6], size: [1.7, 0.75, 0.55], colour: [240, 240, 245]}
  - {label: toilet, shape: box, centre: [6.1, 6.2], size: [0.65, 0.4, 0.75], colour: [235, 235, 240]}
  - {label: sink, shape: box, centre: [4.72, 6.3], size: [0.5, 0.6, 0.85], colour: [225, 225, 230]}
  - {label: towel, shape: box, centre: [6.41, 5.3], size: [0.05, 0.6, 0.5], elevation: 0.9, colour: [90, 150, 190]}
  - {label: trash can, shape: cylinder, centre: [4.7, 5.15], radius: 0.14, height: 0.4, colour: [120, 120, 120]}
  # kitchen
  - {label: counter, shape: box, centre: [10.7, 2.4], size: [0.6, 3.0, 0.9], colour: [125, 105, 90]}
  - {label: refrigerator, shape: box, centre: [10.62, 0.38], size: [0.7, 0.7, 1.8], colour: [215, 220, 225]}
  - {label: oven, shape: box, centre: [9.75, 0.33], size: [0.6, 0.6, 0.9], colour: [60, 60, 65]}
  - {label: cabinet, shape: box, centre: [8.85, 0.33], size: [0.6, 0.6, 0.85], colour: [150, 120, 90]}
  - {label: washing machine, shape: box, centre: [7.95, 0.33], size: [0.6, 0.6, 0.85], colour: [245, 245, 245]}
  - {label: trash can, shape: cylinder, centre: [6.95, 0.3], radius: 0.18, height: 0.6, colour: [90, 90, 90]}
  - {label: cabinet, shape: box, centre: [6.85, 2.5], size: [0.55, 0.9, 2.0], colour: [200, 200, 210]}
  - {label: stool, shape: cylinder, centre: [9.9, 2.0], radius: 0.18, height: 0.65, colour: [60, 60, 160]}
  - {label: stool, shape: cylinder, centre: [9.9, 3.0], radius: 0.18, height: 0.65, colour: [60, 60, 160]}
  # dining room
  - {label: dining table, shape: box, centre: [9.2, 6.4], size: [1.6, 0.9, 0.75], colour: [175, 140, 100]}
  - {label: chair, shape: box, centre: [8.8, 5.5], size: [0.45, 0.45, 0.9], colour: [120, 80, 50]}
  - {label: chair, shape: box, centre: [9.6, 5.5], size: [0.45, 0.45, 0.9], colour: [120, 80, 50]}
  - {label: chair, shape: box, centre: [8.8, 7.3], size: [0.45, 0.45, 0.9], colour: [120, 80, 50]}
  - {label: chair, shape: box, centre: [9.6, 7.3], size: [0.45, 0.45, 0.9], colour: [120, 80, 50]}
  - {label: cabinet, shape: box, centre: [10.75, 6.4], size: [0.45, 1.4, 0.85], colour: [130, 90, 60]}
  - {label: potted plant, shape: cylinder, centre: [6.85, 7.65], radius: 0.25, height: 1.1, colour: [40, 120, 50]}
