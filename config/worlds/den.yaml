# A den (6.5 m x 5 m) for words the label list says otherwise: a sofa against the west wall with
# open floor in front of it (asked for as "the couch"), a desk on the north wall and a dining
# table in the south-east (two tables to tell apart), an armchair, a bookshelf, a floor lamp, a
# plant and a door. The robot starts near the centre.
name: den
size: [6.5, 5.0]
wall_height: 2.6
floor_colour: [140, 120, 95]
wall_colour: [230, 225, 215]
objects:
  - {label: sofa, shape: box, centre: [0.5, 2.4], size: [0.9, 2.0, 0.8], colour: [95, 110, 75]}
  - {label: desk, shape: box, centre: [4.3, 4.6], size: [1.4, 0.7, 0.75], colour: [150, 115, 80]}
  - {label: chair, shape: box, centre: [4.3, 3.95], size: [0.5, 0.5, 0.9], colour: [60, 60, 65]}
  - {label: dining table, shape: box, centre: [4.8, 1.2], size: [1.2, 0.8, 0.75], colour: [175, 140, 100]}
  - {label: armchair, shape: box, centre: [1.1, 0.6], size: [0.8, 0.8, 0.85], yaw_deg: 20, colour: [140, 80, 60]}
  - {label: bookshelf, shape: box, centre: [6.3, 3.3], size: [0.35, 1.4, 1.8], colour: [110, 80, 55]}
  - {label: floor lamp, shape: cylinder, centre: [0.35, 4.6], radius: 0.15, height: 1.6, colour: [215, 200, 130]}
  - {label: potted plant, shape: cylinder, centre: [6.15, 0.4], radius: 0.25, height: 1.1, colour: [45, 125, 55]}
  - {label: door, shape: box, centre: [2.2, 4.97], size: [0.9, 0.06, 2.05], colour: [165, 125, 85]}
