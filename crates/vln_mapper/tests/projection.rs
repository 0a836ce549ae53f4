//! Projection against analytic geometry: a synthetic depth image of a flat floor and a wall at a
//! known distance, rendered with vln_core's camera model, must give obstacle cells on the wall's
//! line, free floor in front of it and unknown cells behind it.

mod common;

use proptest::prelude::*;
use vln_core::{CameraMount, Cell, Intrinsics, Occupancy, Pose2, Stamp};
use vln_mapper::{DepthFrame, DepthImage, MapperConfig, VlMap};

fn frame<'a>(depth: &'a [f32], k: Intrinsics, pose: Pose2) -> DepthFrame<'a> {
    DepthFrame::with_mount(Stamp::default(), DepthImage::F32M(depth), k, &CameraMount::default(), pose)
}

#[test]
fn wall_cells_are_obstacles_at_the_right_distance_and_floor_is_free() {
    let k = Intrinsics::D435_640X480;
    let mount = CameraMount::default();
    let depth = common::render_floor_and_wall(&k, &mount, Some(2.0));
    let mut map = VlMap::new(MapperConfig::default()).unwrap();
    let stats = map.integrate_depth(&frame(&depth, k, Pose2::default())).unwrap();
    assert!(stats.floor_points > 50_000 && stats.obstacle_points > 50_000, "{stats:?}");
    let f = map.frame();
    let wall_col = f.cell_of([2.0, 0.0]).col;

    // Every obstacle cell lies on the wall's column, and the wall's visible part is all obstacle.
    let obstacles: Vec<_> =
        map.records().iter().filter(|r| map.occupancy(r.cell) == Occupancy::Obstacle).collect();
    assert!(obstacles.iter().all(|r| r.cell.col == wall_col), "obstacle off the wall line");
    // Half the horizontal field of view at the wall: atan(320 / 615) -> about +-1.0 m.
    for i in -18..=18 {
        let cell = f.cell_of([2.0, f64::from(i) * 0.05]);
        assert_eq!(map.occupancy(cell), Occupancy::Obstacle, "wall cell {cell:?}");
    }
    assert!(obstacles.len() >= 37 && obstacles.len() <= 46, "{} wall cells", obstacles.len());

    // The wall's heights: from the floor up to where the top image row meets it.
    let wall = map.record(f.cell_of([2.0, 0.0])).unwrap();
    let top_ray = mount.base_from_camera() * nalgebra::Vector3::from(k.ray(320.0, 0.0));
    let origin = mount.base_from_camera().translation.vector;
    let top_z = origin.z + (2.0 - origin.x) / top_ray.x * top_ray.z;
    assert!((f64::from(wall.max_z_m) - top_z).abs() < 0.01, "max {} vs {top_z}", wall.max_z_m);
    assert!(wall.min_z_m < 0.05);

    // Floor in front of the wall: free, with floor-height points only.
    for x in [0.8, 1.0, 1.5, 1.9] {
        let cell = f.cell_of([x, 0.0]);
        assert_eq!(map.occupancy(cell), Occupancy::Free, "floor at {x} m");
        let rec = map.record(cell).unwrap();
        // 1 mm: the depth smoothing averages the floor's depth, which is convex in the image row.
        assert!(rec.floor_points > 0 && rec.max_z_m.abs() < 1e-3, "{rec:?}");
    }
    // Under the camera's blind zone the rays pass over the floor: free without floor points.
    let blind = map.record(f.cell_of([0.3, 0.0])).unwrap();
    assert_eq!(blind.floor_points, 0);
    assert_eq!(blind.occupancy(3), Occupancy::Free);
    // Behind the wall and behind the robot: never observed.
    assert_eq!(map.occupancy(f.cell_of([2.5, 0.0])), Occupancy::Unknown);
    assert!(map.record(f.cell_of([-0.5, 0.0])).is_none());
    // The exported grid says the same as the per-cell state.
    let grid = map.occupancy_grid();
    for rec in map.records() {
        assert_eq!(grid.get(rec.cell), Some(&map.occupancy(rec.cell)));
    }
}

#[test]
fn depth_beyond_range_and_above_ceiling_is_dropped() {
    let k = Intrinsics::D435_640X480.scaled_to(160, 120);
    let mount = CameraMount::default();
    // Only a wall 5 m away: beyond max range 3.5 m everywhere except floor pixels.
    let depth = common::render_floor_and_wall(&k, &mount, Some(5.0));
    let mut map = VlMap::new(MapperConfig::default()).unwrap();
    let stats = map.integrate_depth(&frame(&depth, k, Pose2::default())).unwrap();
    assert_eq!(stats.obstacle_points, 0);
    assert!(stats.out_of_range > 0);
    let far = map.frame().cell_of([3.8, 0.0]);
    assert!(map.record(far).is_none());

    // A low ceiling drops the upper wall points: nothing above it is recorded.
    let config = MapperConfig { ceiling_m: 0.6, robot_height_m: 0.4, ..MapperConfig::default() };
    let depth = common::render_floor_and_wall(&k, &mount, Some(1.5));
    let mut map = VlMap::new(config).unwrap();
    let stats = map.integrate_depth(&frame(&depth, k, Pose2::default())).unwrap();
    assert!(stats.above_ceiling > 0 && stats.high_points > 0);
    assert!(map.records().iter().all(|r| r.max_z_m <= 0.6));
}

#[test]
fn u16_millimetre_depth_gives_the_same_map_as_metres() {
    let k = Intrinsics::D435_640X480.scaled_to(160, 120);
    let mount = CameraMount::default();
    let metres = common::render_floor_and_wall(&k, &mount, Some(2.0));
    let mm: Vec<u16> =
        metres.iter().map(|&d| if d.is_finite() { (d * 1000.0).round() as u16 } else { 0 }).collect();
    let metres_rounded: Vec<f32> = mm.iter().map(|&d| f32::from(d) / 1000.0).collect();
    let mut a = VlMap::new(MapperConfig::default()).unwrap();
    let mut b = VlMap::new(MapperConfig::default()).unwrap();
    a.integrate_depth(&frame(&metres_rounded, k, Pose2::default())).unwrap();
    let fr = DepthFrame::with_mount(Stamp::default(), DepthImage::U16(&mm), k, &mount, Pose2::default());
    b.integrate_depth(&fr).unwrap();
    let occ = |m: &VlMap| m.records().iter().map(|r| (r.cell, m.occupancy(r.cell))).collect::<Vec<_>>();
    assert_eq!(occ(&a), occ(&b));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    /// With the robot anywhere, facing anywhere, the wall 1.5 m ahead of it lands on the cells of
    /// that line in the map frame, and no obstacle appears more than a cell away from it.
    #[test]
    fn wall_follows_the_robot_pose(x in -8.0..8.0f64, y in -8.0..8.0f64, yaw in -3.2..3.2f64) {
        let k = Intrinsics::D435_640X480.scaled_to(320, 240);
        let mount = CameraMount::default();
        let depth = common::render_floor_and_wall(&k, &mount, Some(1.5));
        let pose = Pose2::new(x, y, yaw);
        let mut map = VlMap::new(MapperConfig::default()).unwrap();
        map.integrate_depth(&frame(&depth, k, pose)).unwrap();
        let f = map.frame();
        for i in -12..=12 {
            let p = pose.point_from_base([1.5, f64::from(i) * 0.05]);
            // The wall line may fall on a cell edge: the cell or one of its neighbours is an obstacle.
            let c = f.cell_of(p);
            let hit = (-1..=1).any(|dc| (-1..=1).any(|dr|
                map.occupancy(Cell { col: c.col + dc, row: c.row + dr }) == Occupancy::Obstacle));
            prop_assert!(hit, "no obstacle near wall point {:?}", p);
        }
        for rec in map.records() {
            if map.occupancy(rec.cell) != Occupancy::Obstacle { continue; }
            let centre = f.cell_centre_in_odom(rec.cell);
            let in_base = pose.point_in_base(centre);
            prop_assert!((in_base[0] - 1.5).abs() < 0.075, "obstacle at {:?} in base frame", in_base);
        }
        let free = map.occupancy(f.cell_of(pose.point_from_base([1.0, 0.0])));
        prop_assert_eq!(free, Occupancy::Free);
    }
}
