//! World files (`config/worlds/NAME.yaml`, the format of DESIGN.md): a rectangular room with its
//! border walls implied by `size`, optional interior walls given as segments, and labelled objects
//! (upright boxes with a yaw, upright cylinders). Coordinates are the world frame: metres, x east,
//! y north, z up, origin at the room's corner.

use std::path::Path;

use serde::Deserialize;

use crate::SimError;

/// Label id of pixels with no return (nothing hit within the renderer's reach).
pub const LABEL_NONE: u16 = 0;
/// Label id of the floor.
pub const LABEL_FLOOR: u16 = 1;
/// Label id of every wall, border or interior.
pub const LABEL_WALL: u16 = 2;
/// Label id of the first object of the world file; object `i` (0-based, file order) has id
/// `FIRST_OBJECT_ID + i`.
pub const FIRST_OBJECT_ID: u16 = 3;

/// Slack when checking that objects lie inside the room, metres (so a box flush with a wall passes).
const INSIDE_TOLERANCE_M: f64 = 1e-6;

/// The room as written in the file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldFile {
    name: String,
    size: [f64; 2],
    wall_height: f64,
    floor_colour: [u8; 3],
    wall_colour: [u8; 3],
    #[serde(default)]
    walls: Vec<WallFile>,
    #[serde(default)]
    objects: Vec<ObjectFile>,
}

/// An interior wall as written in the file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WallFile {
    from: [f64; 2],
    to: [f64; 2],
    thickness: f64,
    #[serde(default)]
    colour: Option<[u8; 3]>,
}

/// The shapes an object can have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum ShapeKind {
    Box,
    Cylinder,
}

/// An object as written in the file (one flat struct so that serde_yaml can place its errors).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    label: String,
    shape: ShapeKind,
    centre: [f64; 2],
    #[serde(default)]
    size: Option<[f64; 3]>,
    #[serde(default)]
    radius: Option<f64>,
    #[serde(default)]
    height: Option<f64>,
    #[serde(default)]
    yaw_deg: f64,
    /// Height of the shape's bottom above the floor (a tv on a stand), metres.
    #[serde(default)]
    elevation: f64,
    colour: [u8; 3],
}

/// The geometry of an object: upright, standing at `elevation` above the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box whose footprint is rotated by `yaw_rad` about its centre.
    Box {
        /// Full extents along the box's own x, y and z, metres.
        size_m: [f64; 3],
        /// Rotation of the box's x axis from the world's x axis, radians (counter-clockwise).
        yaw_rad: f64,
    },
    /// An upright cylinder.
    Cylinder {
        /// Radius, metres.
        radius_m: f64,
        /// Height, metres.
        height_m: f64,
    },
}

/// A labelled object of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Lower-case noun phrase, e.g. "green chair".
    pub label: String,
    /// Centre of the footprint in the world frame, metres.
    pub centre_m: [f64; 2],
    /// Height of the bottom face above the floor, metres.
    pub elevation_m: f64,
    /// The shape and its dimensions.
    pub shape: Shape,
    /// Base colour, RGB.
    pub colour: [u8; 3],
}

impl Object {
    /// Top of the object above the floor, metres.
    pub fn top_m(&self) -> f64 {
        self.elevation_m
            + match self.shape {
                Shape::Box { size_m, .. } => size_m[2],
                Shape::Cylinder { height_m, .. } => height_m,
            }
    }

    /// Footprint corners (box) or the bounding square (cylinder), world frame, metres.
    fn footprint_extremes(&self) -> Vec<[f64; 2]> {
        let [cx, cy] = self.centre_m;
        match self.shape {
            Shape::Box { size_m, yaw_rad } => {
                let (s, c) = yaw_rad.sin_cos();
                let (hx, hy) = (size_m[0] / 2.0, size_m[1] / 2.0);
                [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)]
                    .iter()
                    .map(|&(x, y)| [cx + c * x - s * y, cy + s * x + c * y])
                    .collect()
            }
            Shape::Cylinder { radius_m, .. } => {
                vec![[cx - radius_m, cy - radius_m], [cx + radius_m, cy + radius_m]]
            }
        }
    }
}

/// An interior wall: a segment swept up to the wall height with a thickness centred on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// One end of the centre line, world frame, metres.
    pub from_m: [f64; 2],
    /// The other end, metres.
    pub to_m: [f64; 2],
    /// Full thickness, metres.
    pub thickness_m: f64,
    /// Colour, RGB.
    pub colour: [u8; 3],
}

impl Wall {
    /// The wall as an object-like box: centre, full size and yaw.
    pub fn as_box(&self, height_m: f64) -> ([f64; 2], [f64; 3], f64) {
        let dx = self.to_m[0] - self.from_m[0];
        let dy = self.to_m[1] - self.from_m[1];
        let centre = [(self.from_m[0] + self.to_m[0]) / 2.0, (self.from_m[1] + self.to_m[1]) / 2.0];
        (centre, [dx.hypot(dy), self.thickness_m, height_m], dy.atan2(dx))
    }
}

/// A validated world.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// Name of the world.
    pub name: String,
    /// Room extent along x and y, metres.
    pub size_m: [f64; 2],
    /// Height of every wall, metres.
    pub wall_height_m: f64,
    /// Floor colour, RGB.
    pub floor_colour: [u8; 3],
    /// Colour of the border walls (and of interior walls without their own), RGB.
    pub wall_colour: [u8; 3],
    /// Interior walls.
    pub walls: Vec<Wall>,
    /// Labelled objects, in file order (object `i` has label id `FIRST_OBJECT_ID + i`).
    pub objects: Vec<Object>,
}

impl World {
    /// Reads and validates a world file.
    pub fn from_path(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| SimError::Io { path: path.display().to_string(), source })?;
        Self::from_yaml_str(&text).map_err(|e| e.in_file(path))
    }

    /// Parses and validates a world from YAML text.
    pub fn from_yaml_str(text: &str) -> Result<Self, SimError> {
        let file: WorldFile = serde_yaml::from_str(text).map_err(|e| SimError::WorldSyntax {
            file: None,
            line: e.location().map(|l| l.line()),
            column: e.location().map(|l| l.column()),
            message: e.to_string(),
        })?;
        let invalid = |key: &str, index: Option<usize>, field: String, reason: String| {
            SimError::WorldInvalid { file: None, line: locate(text, key, index), field, reason }
        };

        let [sx, sy] = file.size;
        if !(positive(sx) && positive(sy)) {
            return Err(invalid(
                "size",
                None,
                "size".into(),
                format!("room size {sx} x {sy} must be positive"),
            ));
        }
        if !positive(file.wall_height) {
            return Err(invalid(
                "wall_height",
                None,
                "wall_height".into(),
                format!("{} must be positive", file.wall_height),
            ));
        }
        if file.name.trim().is_empty() {
            return Err(invalid("name", None, "name".into(), "must not be empty".into()));
        }

        let inside = |p: [f64; 2]| {
            p[0].is_finite()
                && p[1].is_finite()
                && p[0] >= -INSIDE_TOLERANCE_M
                && p[1] >= -INSIDE_TOLERANCE_M
                && p[0] <= sx + INSIDE_TOLERANCE_M
                && p[1] <= sy + INSIDE_TOLERANCE_M
        };

        let mut walls = Vec::with_capacity(file.walls.len());
        for (i, w) in file.walls.iter().enumerate() {
            let field = |f: &str| format!("walls[{i}].{f}");
            if !positive(w.thickness) {
                return Err(invalid(
                    "walls",
                    Some(i),
                    field("thickness"),
                    format!("{} must be positive", w.thickness),
                ));
            }
            let length = (w.to[0] - w.from[0]).hypot(w.to[1] - w.from[1]);
            if !positive(length) {
                return Err(invalid("walls", Some(i), field("to"), "the wall has zero length".into()));
            }
            for (name, p) in [("from", w.from), ("to", w.to)] {
                if !inside(p) {
                    return Err(invalid(
                        "walls",
                        Some(i),
                        field(name),
                        format!("{p:?} is outside the room (0..{sx}, 0..{sy})"),
                    ));
                }
            }
            walls.push(Wall {
                from_m: w.from,
                to_m: w.to,
                thickness_m: w.thickness,
                colour: w.colour.unwrap_or(file.wall_colour),
            });
        }

        let mut objects = Vec::with_capacity(file.objects.len());
        if file.objects.len() > usize::from(u16::MAX - FIRST_OBJECT_ID) {
            return Err(invalid(
                "objects",
                None,
                "objects".into(),
                "too many objects for 16-bit label ids".into(),
            ));
        }
        for (i, o) in file.objects.iter().enumerate() {
            let field = |f: &str| format!("objects[{i}].{f} ({:?})", o.label);
            let err = |f: &str, reason: String| invalid("objects", Some(i), field(f), reason);
            if o.label.trim().is_empty() {
                return Err(err("label", "must not be empty".into()));
            }
            if !(o.elevation.is_finite() && o.elevation >= 0.0) {
                return Err(err("elevation", format!("{} must be zero or positive", o.elevation)));
            }
            if !o.yaw_deg.is_finite() {
                return Err(err("yaw_deg", format!("{} is not a number", o.yaw_deg)));
            }
            let shape = match o.shape {
                ShapeKind::Box => {
                    if o.radius.is_some() || o.height.is_some() {
                        return Err(err("radius", "a box takes `size`, not `radius`/`height`".into()));
                    }
                    let Some(size) = o.size else {
                        return Err(err("size", "a box needs `size: [x, y, z]`".into()));
                    };
                    if !size.iter().all(|&s| positive(s)) {
                        return Err(err("size", format!("{size:?} must be positive")));
                    }
                    Shape::Box { size_m: size, yaw_rad: o.yaw_deg.to_radians() }
                }
                ShapeKind::Cylinder => {
                    if o.size.is_some() {
                        return Err(err("size", "a cylinder takes `radius` and `height`, not `size`".into()));
                    }
                    let (Some(radius), Some(height)) = (o.radius, o.height) else {
                        return Err(err("radius", "a cylinder needs `radius` and `height`".into()));
                    };
                    if !positive(radius) {
                        return Err(err("radius", format!("{radius} must be positive")));
                    }
                    if !positive(height) {
                        return Err(err("height", format!("{height} must be positive")));
                    }
                    Shape::Cylinder { radius_m: radius, height_m: height }
                }
            };
            let object = Object {
                label: o.label.clone(),
                centre_m: o.centre,
                elevation_m: o.elevation,
                shape,
                colour: o.colour,
            };
            if let Some(p) = object.footprint_extremes().into_iter().find(|&p| !inside(p)) {
                return Err(err(
                    "centre",
                    format!("the object reaches {p:?}, outside the room (0..{sx}, 0..{sy})"),
                ));
            }
            if object.top_m() > file.wall_height + INSIDE_TOLERANCE_M {
                return Err(err("size", format!("the object's top {} m is above the walls", object.top_m())));
            }
            objects.push(object);
        }

        Ok(World {
            name: file.name,
            size_m: file.size,
            wall_height_m: file.wall_height,
            floor_colour: file.floor_colour,
            wall_colour: file.wall_colour,
            walls,
            objects,
        })
    }

    /// The text label of a label id: "none", "floor", "wall" or the object's label.
    pub fn label_of(&self, id: u16) -> Option<&str> {
        match id {
            LABEL_NONE => Some("none"),
            LABEL_FLOOR => Some("floor"),
            LABEL_WALL => Some("wall"),
            _ => self.objects.get(usize::from(id - FIRST_OBJECT_ID)).map(|o| o.label.as_str()),
        }
    }

    /// The label id of object number `index` (file order).
    pub fn object_id(index: usize) -> u16 {
        // Object counts are checked against u16 at load time.
        u16::try_from(index).map_or(u16::MAX, |i| i.saturating_add(FIRST_OBJECT_ID))
    }

    /// Index and object of the first object with this label.
    pub fn find_object(&self, label: &str) -> Option<(usize, &Object)> {
        self.objects.iter().enumerate().find(|(_, o)| o.label == label)
    }
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

/// Best-effort 1-based line of top-level `key` or of item `index` of the block sequence under it.
/// serde_yaml keeps no positions for values, so validation errors find their line from the text.
fn locate(text: &str, key: &str, index: Option<usize>) -> Option<usize> {
    let lines: Vec<&str> = text.lines().collect();
    let key_line = lines
        .iter()
        .position(|l| l.strip_prefix(key).is_some_and(|rest| rest.trim_start().starts_with(':')))?;
    let Some(index) = index else { return Some(key_line + 1) };
    let mut item_indent = None;
    let mut count = 0;
    for (n, line) in lines.iter().enumerate().skip(key_line + 1) {
        let trimmed = line.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let indent = line.len() - trimmed.len();
        if indent == 0 && !trimmed.starts_with('-') {
            break; // next top-level key
        }
        if trimmed.starts_with('-') && item_indent.is_none_or(|i| i == indent) {
            item_indent = Some(indent);
            if count == index {
                return Some(n + 1);
            }
            count += 1;
        }
    }
    Some(key_line + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locate_finds_sequence_items() {
        let text =
            "name: a\nobjects:\n  # comment\n  - {label: x}\n  - label: y\n    shape: box\nwalls: []\n";
        assert_eq!(locate(text, "objects", Some(0)), Some(4));
        assert_eq!(locate(text, "objects", Some(1)), Some(5));
        assert_eq!(locate(text, "walls", None), Some(7));
        assert_eq!(locate(text, "missing", None), None);
    }
}
