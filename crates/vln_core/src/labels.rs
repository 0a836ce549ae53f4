//! Label vocabularies shared by the localizer (its default label list) and the simulator's
//! semantic stand-in (the classes it confuses): data, written once.

/// The most labels one map query may hold: `vln_msgs/QueryMap` carries each cell's best label
/// as an `int16` (-1 for unobserved), so indices run 0..=32767.
pub const MAX_QUERY_LABELS: usize = 1 << 15;

/// The mapper's default semantic colour layer (label i gets colour i): the lab's and homes' common
/// kinds, walls and floor first.
pub const MAP_LAYER_LABELS: [&str; 20] = [
    "wall",
    "floor",
    "chair",
    "table",
    "sofa",
    "bed",
    "cabinet",
    "counter",
    "sink",
    "toilet",
    "plant",
    "tv monitor",
    "door",
    "window",
    "shelf",
    "box",
    "trash can",
    "refrigerator",
    "oven",
    "other",
];

/// The 40 Matterport3D categories (mpcat40, indices 1..=40) that VLMaps uses as its default label
/// list, written as plain phrases for the text encoder.
pub const MATTERPORT_40: [&str; 40] = [
    "wall",
    "floor",
    "chair",
    "door",
    "table",
    "picture",
    "cabinet",
    "cushion",
    "window",
    "sofa",
    "bed",
    "curtain",
    "chest of drawers",
    "plant",
    "sink",
    "stairs",
    "ceiling",
    "toilet",
    "stool",
    "towel",
    "mirror",
    "tv monitor",
    "shower",
    "column",
    "bathtub",
    "counter",
    "fireplace",
    "lighting",
    "beam",
    "railing",
    "shelving",
    "blinds",
    "gym equipment",
    "seating",
    "board panel",
    "furniture",
    "appliances",
    "clothes",
    "objects",
    "misc",
];
