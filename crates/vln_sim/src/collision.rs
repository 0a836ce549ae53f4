//! Exact collision of the base's disk with the world: a straight move of the disk is a ray cast
//! against every obstacle footprint grown by the disk's radius (rounded rectangles for boxes and
//! walls, bigger circles for cylinders) and against the room shrunk by the radius.

use crate::world::{Object, Shape, World};

/// Gap kept between the disk and what it bumps into, so the next move starts collision-free, metres.
pub const CONTACT_GAP_M: f64 = 1e-3;

/// What the base ran into.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Obstacle {
    /// A wall along the room's border.
    BorderWall,
    /// Interior wall `index` of the world file.
    Wall(usize),
    /// Object `index` of the world file, with its label.
    Object {
        /// Index in the world's object list.
        index: usize,
        /// The object's label.
        label: String,
    },
}

/// An obstacle's footprint on the floor, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Footprint {
    /// A rectangle of half sizes `hx`, `hy` along its own axes, turned by the angle of `cos`, `sin`.
    Rect {
        /// Centre, metres.
        centre: [f64; 2],
        /// Half size along its x axis, metres.
        hx: f64,
        /// Half size along its y axis, metres.
        hy: f64,
        /// Cosine of its yaw.
        cos: f64,
        /// Sine of its yaw.
        sin: f64,
    },
    /// A disc.
    Circle {
        /// Centre, metres.
        centre: [f64; 2],
        /// Radius, metres.
        radius: f64,
    },
}

impl Footprint {
    /// A `size` (x, y along its own axes) rectangle at `centre` turned by `yaw_rad`.
    pub fn rect(centre: [f64; 2], size: [f64; 2], yaw_rad: f64) -> Self {
        Footprint::Rect {
            centre,
            hx: size[0] / 2.0,
            hy: size[1] / 2.0,
            cos: yaw_rad.cos(),
            sin: yaw_rad.sin(),
        }
    }

    /// Signed distance from the point `p` to the footprint's edge, metres (negative inside).
    pub fn signed_distance_m(&self, p: [f64; 2]) -> f64 {
        let [x, y] = p;
        match *self {
            Footprint::Rect { centre, hx, hy, cos, sin } => {
                let (px, py) = (x - centre[0], y - centre[1]);
                let lx = (cos * px + sin * py).abs() - hx;
                let ly = (-sin * px + cos * py).abs() - hy;
                if lx > 0.0 || ly > 0.0 {
                    lx.max(0.0).hypot(ly.max(0.0))
                } else {
                    lx.max(ly)
                }
            }
            Footprint::Circle { centre, radius } => (x - centre[0]).hypot(y - centre[1]) - radius,
        }
    }
}

#[derive(Debug, Clone)]
struct Entry {
    footprint: Footprint,
    obstacle: Obstacle,
}

/// The world's obstacles as seen by a disk of a fixed radius.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    size_m: [f64; 2],
    radius_m: f64,
    entries: Vec<Entry>,
}

/// The footprint of an object on the floor.
pub fn object_footprint(o: &Object) -> Footprint {
    match o.shape {
        Shape::Box { size_m, yaw_rad } => Footprint::rect(o.centre_m, [size_m[0], size_m[1]], yaw_rad),
        Shape::Cylinder { radius_m, .. } => Footprint::Circle { centre: o.centre_m, radius: radius_m },
    }
}

impl CollisionWorld {
    /// Footprints of every wall and object of `world` for a disk of `radius_m`.
    pub fn new(world: &World, radius_m: f64) -> Self {
        let mut entries = Vec::new();
        for (i, wall) in world.walls.iter().enumerate() {
            let (centre, size, yaw) = wall.as_box(world.wall_height_m);
            entries.push(Entry {
                footprint: Footprint::rect(centre, [size[0], size[1]], yaw),
                obstacle: Obstacle::Wall(i),
            });
        }
        for (index, o) in world.objects.iter().enumerate() {
            entries.push(Entry {
                footprint: object_footprint(o),
                obstacle: Obstacle::Object { index, label: o.label.clone() },
            });
        }
        Self { size_m: world.size_m, radius_m, entries }
    }

    /// Distance from the disk's edge at `centre_m` to the nearest obstacle, metres (negative when
    /// the disk overlaps something).
    pub fn clearance_m(&self, centre_m: [f64; 2]) -> f64 {
        let [x, y] = centre_m;
        let mut best = x.min(y).min(self.size_m[0] - x).min(self.size_m[1] - y);
        for e in &self.entries {
            best = best.min(e.footprint.signed_distance_m(centre_m));
        }
        best - self.radius_m
    }

    /// Moves the disk from `start_m` along the unit direction `dir` by up to `dist_m` (>= 0).
    /// Returns the distance travelled and what stopped it, if anything.
    pub fn sweep(&self, start_m: [f64; 2], dir: [f64; 2], dist_m: f64) -> (f64, Option<Obstacle>) {
        let r = self.radius_m;
        let mut hit_t = f64::INFINITY;
        let mut hit: Option<Obstacle> = None;
        // The border: leave the room shrunk by the radius.
        for k in 0..2 {
            if dir[k].abs() < 1e-12 {
                continue;
            }
            let bound = if dir[k] > 0.0 { self.size_m[k] - r } else { r };
            let t = ((bound - start_m[k]) / dir[k]).max(0.0);
            if t < hit_t {
                hit_t = t;
                hit = Some(Obstacle::BorderWall);
            }
        }
        for e in &self.entries {
            let t = match e.footprint {
                Footprint::Rect { centre, hx, hy, cos, sin } => {
                    let (px, py) = (start_m[0] - centre[0], start_m[1] - centre[1]);
                    let o = [cos * px + sin * py, -sin * px + cos * py];
                    let d = [cos * dir[0] + sin * dir[1], -sin * dir[0] + cos * dir[1]];
                    let mut t = ray_rect(o, d, hx + r, hy).min(ray_rect(o, d, hx, hy + r));
                    for c in [[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]] {
                        t = t.min(ray_circle([o[0] - c[0], o[1] - c[1]], d, r));
                    }
                    t
                }
                Footprint::Circle { centre, radius } => {
                    ray_circle([start_m[0] - centre[0], start_m[1] - centre[1]], dir, radius + r)
                }
            };
            if t < hit_t {
                hit_t = t;
                hit = Some(e.obstacle.clone());
            }
        }
        if hit_t - CONTACT_GAP_M >= dist_m {
            (dist_m, None)
        } else {
            ((hit_t - CONTACT_GAP_M).max(0.0), hit)
        }
    }
}

/// Entry distance of the ray o + t d (unit d) into the centred rectangle |x| <= hx, |y| <= hy;
/// infinity when it misses or starts inside (so a disk that overlaps can still back out).
fn ray_rect(o: [f64; 2], d: [f64; 2], hx: f64, hy: f64) -> f64 {
    let half = [hx, hy];
    let mut t_near = f64::NEG_INFINITY;
    let mut t_far = f64::INFINITY;
    for k in 0..2 {
        if d[k].abs() < 1e-12 {
            if o[k].abs() > half[k] {
                return f64::INFINITY;
            }
            continue;
        }
        let (mut t0, mut t1) = ((-half[k] - o[k]) / d[k], (half[k] - o[k]) / d[k]);
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
        }
        t_near = t_near.max(t0);
        t_far = t_far.min(t1);
    }
    if t_near > t_far || t_near < 0.0 {
        f64::INFINITY
    } else {
        t_near
    }
}

/// Entry distance of the ray o + t d (unit d) into the circle of `radius` at the origin.
fn ray_circle(o: [f64; 2], d: [f64; 2], radius: f64) -> f64 {
    let b = o[0] * d[0] + o[1] * d[1];
    let c = o[0] * o[0] + o[1] * o[1] - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    let t = -b - disc.sqrt();
    if t < 0.0 {
        f64::INFINITY
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_primitives() {
        assert!((ray_rect([-2.0, 0.0], [1.0, 0.0], 1.0, 1.0) - 1.0).abs() < 1e-12);
        assert!(ray_rect([-2.0, 2.0], [1.0, 0.0], 1.0, 1.0).is_infinite());
        assert!(ray_rect([0.0, 0.0], [1.0, 0.0], 1.0, 1.0).is_infinite());
        assert!((ray_circle([-3.0, 0.0], [1.0, 0.0], 1.0) - 2.0).abs() < 1e-12);
        assert!(ray_circle([-3.0, 1.5], [1.0, 0.0], 1.0).is_infinite());
    }
}
