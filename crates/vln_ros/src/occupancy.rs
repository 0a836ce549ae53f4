//! `nav_msgs/OccupancyGrid` and the cores' occupancy windows. The message is a plain ROS grid in
//! the odometry frame (rows along +y, the standard for rviz and map_server): cell values -1
//! unknown, 0 free, 100 obstacle. The core's cells (rows down = -y) are the same 5 cm lattice, so
//! the conversion flips rows and keeps every cell where it is in the odometry frame.

use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid};
use vln_msgs::nav_msgs;

use crate::convert::{quaternion_from_yaw, time_from_stamp, yaw_from_quaternion};
use crate::RosError;

/// Message values at or above this count as obstacles (nav_msgs' convention: 0..=100 is the
/// occupancy probability in percent).
pub const OBSTACLE_THRESHOLD: i8 = 50;

fn bad(reason: String) -> RosError {
    RosError::BadMessage { kind: "nav_msgs/OccupancyGrid", reason }
}

/// The core window of an occupancy message whose grid is axis-aligned with the odometry frame.
/// The returned window's [`MapFrame`] has the message's resolution and puts the odometry origin at
/// the centre of cell (0, 0); consumers work in odometry coordinates, so any frame on the same
/// lattice is as good as the mapper's own.
pub fn occupancy_from_msg(msg: &nav_msgs::OccupancyGrid) -> Result<OccupancyGrid, RosError> {
    let info = &msg.info;
    let res = f64::from(info.resolution);
    if !(res.is_finite() && res > 0.0) {
        return Err(bad(format!("resolution {res} m is not positive")));
    }
    let (w, h) = (info.width as usize, info.height as usize);
    if msg.data.len() != w * h {
        return Err(bad(format!("{} values for {}x{} cells", msg.data.len(), w, h)));
    }
    let o = &info.origin;
    let q = &o.orientation;
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if !(o.position.x.is_finite() && o.position.y.is_finite() && (norm - 1.0).abs() < 1e-3) {
        return Err(bad("origin pose is not finite or its quaternion is not a unit".into()));
    }
    let yaw = yaw_from_quaternion(q);
    if yaw.abs() > 1e-3 {
        return Err(bad(format!("grid rotated by {:.3} rad; only axis-aligned grids are supported", yaw)));
    }
    let frame = MapFrame { resolution_m: res, width_cells: 1, height_cells: 1 };
    // Centre of message cell (i, j) is origin + (i + 0.5, j + 0.5) * res; core column = x / res,
    // core row = -y / res (cell (0, 0) is centred on the odometry origin).
    let col0 = ((o.position.x + 0.5 * res) / res).round() as i32;
    let top_row = (-(o.position.y + (h as f64 - 0.5) * res) / res).round() as i32;
    let mut grid = OccupancyGrid::filled(
        frame,
        Cell { col: col0, row: top_row },
        w as u32,
        h as u32,
        Occupancy::Unknown,
    );
    for r in 0..h {
        let j = h - 1 - r;
        for i in 0..w {
            let v = msg.data[j * w + i];
            grid.data[r * w + i] = match v {
                v if v < 0 => Occupancy::Unknown,
                v if v >= OBSTACLE_THRESHOLD => Occupancy::Obstacle,
                _ => Occupancy::Free,
            };
        }
    }
    Ok(grid)
}

/// An occupancy window as a message in `frame_id` (the odometry frame), for rviz and the controller.
pub fn occupancy_to_msg(
    grid: &OccupancyGrid,
    frame_id: &str,
    stamp: vln_core::Stamp,
) -> nav_msgs::OccupancyGrid {
    let res = grid.frame.resolution_m;
    let (w, h) = (grid.width as usize, grid.height as usize);
    let bottom = Cell { col: grid.origin.col, row: grid.origin.row + h as i32 - 1 };
    let centre = grid.frame.cell_centre_in_odom(bottom);
    let mut msg = nav_msgs::OccupancyGrid::default();
    msg.header.frame_id = frame_id.into();
    msg.header.stamp = time_from_stamp(stamp);
    msg.info.map_load_time = msg.header.stamp;
    msg.info.resolution = res as f32;
    msg.info.width = grid.width;
    msg.info.height = grid.height;
    msg.info.origin.position.x = centre[0] - 0.5 * res;
    msg.info.origin.position.y = centre[1] - 0.5 * res;
    msg.info.origin.orientation = quaternion_from_yaw(0.0);
    msg.data = vec![-1; w * h];
    for r in 0..h {
        let j = h - 1 - r;
        for i in 0..w {
            msg.data[j * w + i] = match grid.data[r * w + i] {
                Occupancy::Unknown => -1,
                Occupancy::Free => 0,
                Occupancy::Obstacle => 100,
            };
        }
    }
    msg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_keep_their_odometry_position_both_ways() {
        let frame = MapFrame::new(0.05, 20.0, 20.0).unwrap();
        let mut grid = OccupancyGrid::filled(frame, Cell { col: 190, row: 195 }, 30, 20, Occupancy::Free);
        let obstacle_at = [0.4, -0.3];
        *grid.get_mut(frame.cell_of(obstacle_at)).unwrap() = Occupancy::Obstacle;
        *grid.get_mut(frame.cell_of([-0.2, 0.2])).unwrap() = Occupancy::Unknown;
        let msg = occupancy_to_msg(&grid, "odom", vln_core::Stamp::from_secs_f64(1.0));
        // In the message, +y is up the rows: the obstacle's cell holds 100 at its odometry position.
        let res = 0.05;
        let i = ((obstacle_at[0] - msg.info.origin.position.x) / res).floor() as usize;
        let j = ((obstacle_at[1] - msg.info.origin.position.y) / res).floor() as usize;
        assert_eq!(msg.data[j * 30 + i], 100);
        let back = occupancy_from_msg(&msg).unwrap();
        for p in [obstacle_at, [-0.2, 0.2], [0.0, 0.0], [0.7, 0.3]] {
            let a = grid.get(grid.frame.cell_of(p)).copied();
            let b = back.get(back.frame.cell_of(p)).copied();
            assert_eq!(a, b, "cell at {p:?}");
        }
        assert_eq!(back.data.iter().filter(|c| **c == Occupancy::Obstacle).count(), 1);
    }

    #[test]
    fn broken_grids_are_refused() {
        let mut msg = nav_msgs::OccupancyGrid::default();
        msg.info.resolution = 0.05;
        msg.info.width = 2;
        msg.info.height = 2;
        msg.info.origin.orientation = quaternion_from_yaw(0.0);
        msg.data = vec![0; 3];
        assert!(occupancy_from_msg(&msg).unwrap_err().to_string().contains("3 values"));
        msg.data = vec![0; 4];
        assert!(occupancy_from_msg(&msg).is_ok());
        msg.info.origin.orientation = quaternion_from_yaw(0.5);
        assert!(occupancy_from_msg(&msg).unwrap_err().to_string().contains("rotated"));
        msg.info.origin.orientation = quaternion_from_yaw(0.0);
        msg.info.resolution = 0.0;
        assert!(occupancy_from_msg(&msg).is_err());
    }
}
