//! The contact layer: obstacles learned from the bumper, as costmap_2d's bumper / range layers do.
//! A forward step that ends against something the camera never saw (a chair corner outside the
//! field of view) leaves the occupancy map blind to it; the planner would send the robot into it
//! again and again. On contact, the cells in an arc just in front of the footprint, around the
//! pressed bumper's direction, are remembered as obstacles and laid over the mapper's grid before
//! inflation, so the next plan goes round them.
//!
//! Lifetime: a contact is kept for [`ContactConfig::keep_actions`] moving actions (across goals,
//! since one instruction's steps share the room), and the oldest is dropped beyond
//! [`ContactConfig::max_contacts`]. A later "free" cell on the map does not clear it: the mapper
//! calls a cell free when it saw floor there, which says nothing about a low or overhanging
//! obstacle the depth band missed, and that is exactly what a bumper finds.

use std::borrow::Cow;
use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use vln_core::{Cell, Occupancy, OccupancyGrid, Pose2};

use crate::ControllerError;

/// Which part of the bumper was pressed (kobuki_msgs/BumperEvent's LEFT / CENTER / RIGHT).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BumperSide {
    /// The left bumper.
    Left,
    /// The centre bumper (also what a simulator that only knows "contact" would report).
    Centre,
    /// The right bumper.
    Right,
}

impl BumperSide {
    /// kobuki_msgs/BumperEvent's `bumper` field (0 left, 1 centre, 2 right).
    pub fn from_kobuki(bumper: u8) -> Option<Self> {
        match bumper {
            0 => Some(Self::Left),
            1 => Some(Self::Centre),
            2 => Some(Self::Right),
            _ => None,
        }
    }
}

/// Parameters of the contact layer (section `planner.contact` of the controller config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactConfig {
    /// Whether bumper contacts are marked at all.
    pub enabled: bool,
    /// Radial depth of the marked band beyond the footprint's edge, metres.
    pub depth_m: f64,
    /// Half the angle of the marked arc around the pressed bumper's direction, degrees (30: each
    /// of the Kobuki's three bumpers covers about a third of the front).
    pub half_angle_deg: f64,
    /// Direction of the left / right bumpers from straight ahead, degrees (Kobuki: about 45).
    pub side_angle_deg: f64,
    /// A contact is forgotten after this many further moving actions (something that moved away,
    /// a person, stops blocking the way); 0 keeps contacts until the controller is rebuilt.
    pub keep_actions: u32,
    /// At most this many contacts are kept; the oldest goes first.
    pub max_contacts: usize,
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            depth_m: 0.05,
            half_angle_deg: 30.0,
            side_angle_deg: 45.0,
            keep_actions: 300,
            max_contacts: 100,
        }
    }
}

impl ContactConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ControllerError> {
        let bad = |msg: String| Err(ControllerError::InvalidConfig(msg));
        if !(self.depth_m.is_finite() && self.depth_m > 0.0 && self.depth_m <= 0.5) {
            return bad(format!("planner.contact.depth_m must be in (0, 0.5], got {}", self.depth_m));
        }
        if !(self.half_angle_deg.is_finite() && self.half_angle_deg >= 0.0 && self.half_angle_deg <= 90.0) {
            return bad(format!(
                "planner.contact.half_angle_deg must be in [0, 90], got {}",
                self.half_angle_deg
            ));
        }
        if !(self.side_angle_deg.is_finite() && self.side_angle_deg >= 0.0 && self.side_angle_deg <= 90.0) {
            return bad(format!(
                "planner.contact.side_angle_deg must be in [0, 90], got {}",
                self.side_angle_deg
            ));
        }
        if self.max_contacts == 0 {
            return bad("planner.contact.max_contacts must be at least 1".into());
        }
        Ok(())
    }
}

/// One remembered contact: the points (odometry frame) marked as obstacles.
#[derive(Debug, Clone, PartialEq)]
struct Contact {
    /// The moving-action count when it was recorded.
    at_action: u64,
    points_in_odom: Vec<[f64; 2]>,
}

/// Obstacles found by the bumper, laid over the mapper's occupancy grid.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactLayer {
    config: ContactConfig,
    robot_radius_m: f64,
    contacts: VecDeque<Contact>,
    actions: u64,
}

impl ContactLayer {
    /// An empty layer for a footprint of `robot_radius_m`.
    pub fn new(config: ContactConfig, robot_radius_m: f64) -> Result<Self, ControllerError> {
        config.validate()?;
        Ok(Self { config, robot_radius_m, contacts: VecDeque::new(), actions: 0 })
    }

    /// Records a contact of `side` with the robot at `pose` (odometry frame): the arc of the band
    /// `depth_m` deep in front of the footprint, sampled finely enough that every cell of
    /// `resolution_m` it crosses gets a point. Returns whether it was marked (the layer may be
    /// disabled).
    pub fn record(
        &mut self,
        pose: Pose2,
        side: BumperSide,
        resolution_m: f64,
    ) -> Result<bool, ControllerError> {
        if !(pose.x_m.is_finite() && pose.y_m.is_finite() && pose.yaw_rad.is_finite()) {
            return Err(ControllerError::InvalidInput(format!("non-finite contact pose {pose:?}")));
        }
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(ControllerError::InvalidInput(format!(
                "resolution {resolution_m} m is not positive"
            )));
        }
        if !self.config.enabled {
            return Ok(false);
        }
        let cfg = &self.config;
        let centre_rad = pose.yaw_rad
            + match side {
                BumperSide::Left => cfg.side_angle_deg.to_radians(),
                BumperSide::Centre => 0.0,
                BumperSide::Right => -cfg.side_angle_deg.to_radians(),
            };
        let half_rad = cfg.half_angle_deg.to_radians();
        let step_m = resolution_m / 2.0;
        let radial = (cfg.depth_m / step_m).ceil().max(1.0) as usize;
        let mut points_in_odom = Vec::new();
        for i in 0..=radial {
            // From just outside the footprint's edge to the band's depth.
            let r = self.robot_radius_m + step_m + cfg.depth_m * i as f64 / radial as f64;
            let along = (2.0 * half_rad * r / step_m).ceil().max(1.0) as usize;
            for j in 0..=along {
                let a = centre_rad - half_rad + 2.0 * half_rad * j as f64 / along as f64;
                points_in_odom.push([pose.x_m + r * a.cos(), pose.y_m + r * a.sin()]);
            }
        }
        tracing::debug!(
            x_m = pose.x_m,
            y_m = pose.y_m,
            ?side,
            points = points_in_odom.len(),
            "bumper contact"
        );
        self.contacts.push_back(Contact { at_action: self.actions, points_in_odom });
        while self.contacts.len() > self.config.max_contacts {
            self.contacts.pop_front();
        }
        Ok(true)
    }

    /// Counts one moving action and forgets the contacts older than `keep_actions`.
    pub fn on_moving_action(&mut self) {
        self.actions += 1;
        let keep = u64::from(self.config.keep_actions);
        if keep > 0 {
            let now = self.actions;
            self.contacts.retain(|c| now - c.at_action <= keep);
        }
    }

    /// Forgets every contact (a new episode in a known-new place).
    pub fn clear(&mut self) {
        self.contacts.clear();
    }

    /// Contacts kept.
    pub fn len(&self) -> usize {
        self.contacts.len()
    }

    /// Whether no contact is kept.
    pub fn is_empty(&self) -> bool {
        self.contacts.is_empty()
    }

    /// Whether a disc of `radius_m` driving `distance_m` straight ahead from `pose` would touch a
    /// contact point that lies ahead of its centre. The points themselves are tested, not their
    /// cells: a cell's square reaches into the footprint of the robot that marked it, and would
    /// forbid every heading short of turning fully away, while a disc touching a point can leave
    /// it at any heading 90 deg or more from it (the planner's way out of the inflation).
    pub fn blocks_forward(&self, pose: Pose2, distance_m: f64, radius_m: f64) -> bool {
        let heading = [pose.yaw_rad.cos(), pose.yaw_rad.sin()];
        self.contacts.iter().flat_map(|c| c.points_in_odom.iter()).any(|p| {
            let rel = [p[0] - pose.x_m, p[1] - pose.y_m];
            let along = rel[0] * heading[0] + rel[1] * heading[1];
            if along <= 0.0 {
                return false;
            }
            let t = along.min(distance_m);
            (rel[0] - t * heading[0]).hypot(rel[1] - t * heading[1]) < radius_m
        })
    }

    /// The cells of `occupancy`'s frame that the kept contacts mark.
    pub fn cells(&self, occupancy: &OccupancyGrid) -> Vec<Cell> {
        let mut cells: Vec<Cell> = self
            .contacts
            .iter()
            .flat_map(|c| c.points_in_odom.iter().map(|p| occupancy.frame.cell_of(*p)))
            .collect();
        cells.sort_by_key(|c| (c.row, c.col));
        cells.dedup();
        cells
    }

    /// `occupancy` with the contact cells as obstacles, its window widened to hold them; the grid
    /// itself when no contact is kept.
    pub fn overlay<'a>(&self, occupancy: &'a OccupancyGrid) -> Cow<'a, OccupancyGrid> {
        let cells = self.cells(occupancy);
        if cells.is_empty() {
            return Cow::Borrowed(occupancy);
        }
        let o = occupancy.origin;
        let (mut c0, mut r0) = (i64::from(o.col), i64::from(o.row));
        let (mut c1, mut r1) = (c0 + i64::from(occupancy.width) - 1, r0 + i64::from(occupancy.height) - 1);
        if occupancy.width == 0 || occupancy.height == 0 {
            (c0, r0, c1, r1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        }
        for c in &cells {
            c0 = c0.min(i64::from(c.col));
            r0 = r0.min(i64::from(c.row));
            c1 = c1.max(i64::from(c.col));
            r1 = r1.max(i64::from(c.row));
        }
        // Contacts lie next to the robot, and the robot next to the map: the window stays small.
        let origin = Cell { col: c0 as i32, row: r0 as i32 };
        let (width, height) = ((c1 - c0 + 1) as u32, (r1 - r0 + 1) as u32);
        let mut merged = if origin == o && width == occupancy.width && height == occupancy.height {
            occupancy.clone()
        } else {
            let mut m = OccupancyGrid::filled(occupancy.frame, origin, width, height, Occupancy::Unknown);
            for (cell, value) in occupancy.iter() {
                if let Some(v) = m.get_mut(cell) {
                    *v = *value;
                }
            }
            m
        };
        for cell in cells {
            if let Some(v) = merged.get_mut(cell) {
                *v = Occupancy::Obstacle;
            }
        }
        Cow::Owned(merged)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vln_core::MapFrame;

    fn grid() -> OccupancyGrid {
        let frame = MapFrame::new(0.05, 10.0, 10.0).unwrap();
        OccupancyGrid::filled(frame, Cell { col: 90, row: 90 }, 20, 20, Occupancy::Free)
    }

    #[test]
    fn a_centre_contact_marks_an_arc_just_in_front_of_the_footprint() {
        let g = grid();
        let mut layer = ContactLayer::new(ContactConfig::default(), 0.18).unwrap();
        assert!(matches!(layer.overlay(&g), Cow::Borrowed(_)));
        let pose = Pose2::new(0.0, 0.0, 90f64.to_radians()); // facing +y
        layer.record(pose, BumperSide::Centre, 0.05).unwrap();
        let cells = layer.cells(&g);
        assert!(!cells.is_empty());
        for cell in &cells {
            let c = g.frame.cell_centre_in_odom(*cell);
            let r = c[0].hypot(c[1]);
            let bearing = c[1].atan2(c[0]) - pose.yaw_rad;
            // Within the band (plus half a cell diagonal) and the arc (plus a cell at that range).
            assert!(r > 0.205 - 0.036 && r < 0.255 + 0.036, "{c:?} at {r}");
            assert!(bearing.abs() < 30f64.to_radians() + 0.05 / 0.15, "{c:?} at {bearing}");
        }
        // The cell straight ahead is marked, the robot's own centre is not.
        assert!(cells.contains(&g.frame.cell_of([0.0, 0.2])));
        assert!(!cells.contains(&g.frame.cell_of([0.0, 0.0])));
        let merged = layer.overlay(&g);
        assert_eq!(merged.get(g.frame.cell_of([0.0, 0.2])), Some(&Occupancy::Obstacle));
        assert_eq!(merged.get(g.frame.cell_of([0.0, -0.2])), Some(&Occupancy::Free));
        // A left press marks the left front, not the right.
        let mut left = ContactLayer::new(ContactConfig::default(), 0.18).unwrap();
        left.record(Pose2::new(0.0, 0.0, 0.0), BumperSide::Left, 0.05).unwrap();
        let cells = left.cells(&g);
        assert!(cells.contains(&g.frame.cell_of([0.15, 0.15])));
        assert!(!cells.contains(&g.frame.cell_of([0.15, -0.15])));
    }

    #[test]
    fn forward_is_blocked_into_the_contact_and_free_at_ninety_degrees_from_its_arc() {
        let mut layer = ContactLayer::new(ContactConfig::default(), 0.18).unwrap();
        layer.record(Pose2::new(0.0, 0.0, 0.0), BumperSide::Centre, 0.05).unwrap();
        let blocked = |deg: f64| layer.blocks_forward(Pose2::new(0.0, 0.0, deg.to_radians()), 0.25, 0.18);
        assert!(blocked(0.0) && blocked(45.0) && blocked(-45.0));
        // The arc spans +-30 deg: 90 deg beyond its ends the way is free, and behind it too.
        assert!(!blocked(125.0) && !blocked(-125.0) && !blocked(180.0));
    }

    #[test]
    fn contacts_outside_the_window_widen_it_and_expire_after_keep_actions() {
        let g = grid(); // covers x, y in about [-0.5, 0.5]
        let cfg = ContactConfig { keep_actions: 3, ..ContactConfig::default() };
        let mut layer = ContactLayer::new(cfg, 0.18).unwrap();
        layer.record(Pose2::new(0.4, 0.0, 0.0), BumperSide::Centre, 0.05).unwrap();
        let merged = layer.overlay(&g);
        assert!(merged.width > g.width, "widened to hold the contact at x = 0.6");
        assert_eq!(merged.get(g.frame.cell_of([0.6, 0.0])), Some(&Occupancy::Obstacle));
        // The old window's cells keep their values.
        assert_eq!(merged.get(g.frame.cell_of([-0.3, 0.3])), Some(&Occupancy::Free));
        for _ in 0..3 {
            layer.on_moving_action();
        }
        assert_eq!(layer.len(), 1);
        layer.on_moving_action();
        assert!(layer.is_empty(), "forgotten after keep_actions moving actions");
    }

    #[test]
    fn bad_config_and_input_are_refused_and_disabled_marks_nothing() {
        assert!(ContactLayer::new(ContactConfig { depth_m: 0.0, ..ContactConfig::default() }, 0.18).is_err());
        assert!(
            ContactLayer::new(ContactConfig { max_contacts: 0, ..ContactConfig::default() }, 0.18).is_err()
        );
        let mut layer = ContactLayer::new(ContactConfig::default(), 0.18).unwrap();
        assert!(layer.record(Pose2::new(f64::NAN, 0.0, 0.0), BumperSide::Centre, 0.05).is_err());
        let mut off =
            ContactLayer::new(ContactConfig { enabled: false, ..ContactConfig::default() }, 0.18).unwrap();
        assert!(!off.record(Pose2::default(), BumperSide::Centre, 0.05).unwrap());
        assert!(off.is_empty());
        assert_eq!(BumperSide::from_kobuki(2), Some(BumperSide::Right));
        assert_eq!(BumperSide::from_kobuki(7), None);
    }
}
