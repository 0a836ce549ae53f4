# A living room (7 m x 5 m): sofa facing the tv, a coffee table between them, an armchair, a
# bookshelf and a door. The robot starts at the centre (3.5, 2.5) facing +x (towards the tv).
name: living_room
size: [7.0, 5.0]
wall_height: 2.6
floor_colour: [150, 115, 80]
wall_colour: [235, 228, 210]
objects:
  - {label: sofa, shape: box, centre: [1.2, 2.5], size: [0.9, 2.0, 0.8], colour: [70, 90, 140]}
  - {label: coffee table, shape: box, centre: [2.3, 2.5], size: [0.6, 1.1, 0.45], colour: [90, 60, 40]}
  - {label: tv stand, shape: box, centre: [6.75, 2.5], size: [0.45, 1.6, 0.5], colour: [60, 50, 45]}
  - {label: tv, shape: box, centre: [6.8, 2.5], size: [0.1, 1.2, 0.7], elevation: 0.55, colour: [20, 20, 25]}
  - {label: armchair, shape: box, centre: [5.2, 0.8], size: [0.8, 0.8, 0.85], yaw_deg: 35, colour: [150, 60, 60]}
  - {label: bookshelf, shape: box, centre: [3.5, 4.8], size: [1.8, 0.35, 2.0], colour: [120, 85, 55]}
  - {label: floor lamp, shape: cylinder, centre: [0.4, 4.5], radius: 0.15, height: 1.6, colour: [220, 200, 120]}
  - {label: potted plant, shape: cylinder, centre: [6.6, 4.5], radius: 0.25, height: 1.1, colour: [40, 130, 50]}
  - {label: door, shape: box, centre: [3.0, 0.03], size: [0.9, 0.06, 2.05], colour: [170, 130, 90]}
  - {label: side table, shape: cylinder, centre: [0.5, 1.0], radius: 0.25, height: 0.55, colour: [200, 190, 170]}
