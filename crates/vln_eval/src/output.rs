//! Outputs of an evaluation: the summary per experiment group (the columns of the paper's Tables
//! I to III: success rate within 1.0 m and 0.5 m, distance to goal, steps; and SPL with the
//! lengths of the paths travelled and of the shortest ones), its text table, and
//! the per-task images (each with a 1 m scale bar and a legend, [`crate::draw`]).

use std::path::Path;

use image::{imageops, Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_line_segment_mut, draw_polygon_mut};
use imageproc::point::Point;
use serde::{Deserialize, Serialize};
use vln_core::{Occupancy, Pose2};
use vln_mapper::{semantic_image, UNOBSERVED_COLOUR};
use vln_sim::{Shape, World};

use crate::draw::{occupancy_legend, semantic_legend, with_panel, LegendEntry, Swatch};
use crate::runner::{EpisodeRecord, TaskResult};
use crate::score::GoalRegion;
use crate::task::Task;
use crate::EvalError;

/// The results of one experiment group. Every rate is outcome-aware: a task counts only when its
/// episode said it succeeded *and* the robot really is there ([`crate::score`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupSummary {
    /// The group.
    pub group: String,
    /// Tasks in it.
    pub tasks: usize,
    /// Fraction that succeeded: in the goal region (or the task's success radius) and every
    /// checkpoint held.
    pub success_rate: f64,
    /// Fraction that succeeded within 0.5 m of the point goal.
    pub success_rate_0_5m: f64,
    /// Fraction that succeeded within 0.1 m of the point goal.
    pub success_rate_0_1m: f64,
    /// Fraction whose episode said it succeeded (wherever the robot was).
    pub said_succeeded: f64,
    /// Fraction that said it succeeded at the wrong object (`TaskResult::wrong_object`).
    #[serde(default)]
    pub wrong_object_rate: f64,
    /// Tasks that could not be run (outcome `error`); they count as failures.
    pub errors: usize,
    /// Mean distance from the final position to the point goal, metres (tasks that ran).
    pub mean_dist_m: f64,
    /// Its standard deviation (population), metres.
    pub std_dist_m: f64,
    /// Largest distance, metres.
    pub max_dist_m: f64,
    /// Mean moving actions.
    pub mean_steps: f64,
    /// Pure motion: the mean asked distance, metres.
    pub asked_m: Option<f64>,
    /// Pure motion: the mean distance really travelled, metres (the paper's Table I).
    pub mean_travelled_m: Option<f64>,
    /// Pure motion: the mean of |travelled - asked|, metres.
    pub mean_motion_error_m: Option<f64>,
    /// Mean SPL (success weighted by path length, [`crate::spl`]) over the tasks where it is
    /// defined; none when it is defined for none (a landmark not in the world, a goal that cannot
    /// be reached).
    #[serde(default)]
    pub spl: Option<f64>,
    /// How many tasks the mean SPL is over.
    #[serde(default)]
    pub spl_tasks: usize,
    /// Mean length of the path really travelled, metres (tasks that ran).
    #[serde(default)]
    pub mean_path_length_m: Option<f64>,
    /// Mean length of the shortest path in the true free space, metres (tasks that have one).
    #[serde(default)]
    pub mean_shortest_path_m: Option<f64>,
}

/// Every group and all tasks together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Per group, in order of first appearance.
    pub groups: Vec<GroupSummary>,
    /// All tasks.
    pub overall: GroupSummary,
}

fn mean_of(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

fn group_summary(group: &str, results: &[&TaskResult]) -> GroupSummary {
    let n = results.len().max(1) as f64;
    let rate = |f: &dyn Fn(&TaskResult) -> bool| results.iter().filter(|r| f(r)).count() as f64 / n;
    let ran: Vec<&TaskResult> = results.iter().copied().filter(|r| r.dist_to_goal_m.is_finite()).collect();
    let dists: Vec<f64> = ran.iter().map(|r| r.dist_to_goal_m).collect();
    let mean_dist = mean_of(&dists).unwrap_or(f64::NAN);
    let var = mean_of(&dists.iter().map(|d| (d - mean_dist).powi(2)).collect::<Vec<_>>()).unwrap_or(f64::NAN);
    let motion: Vec<(f64, f64)> = ran.iter().filter_map(|r| Some((r.asked_m?, r.travelled_m?))).collect();
    let asked: Vec<f64> = motion.iter().map(|m| m.0).collect();
    let travelled: Vec<f64> = motion.iter().map(|m| m.1).collect();
    let errors: Vec<f64> = motion.iter().map(|(a, t)| (t - a).abs()).collect();
    let spls: Vec<f64> = results.iter().filter_map(|r| r.spl).collect();
    let paths: Vec<f64> = results.iter().filter_map(|r| r.path_length_m).collect();
    let shortest: Vec<f64> = results.iter().filter_map(|r| r.shortest_path_m).collect();
    GroupSummary {
        group: group.to_owned(),
        tasks: results.len(),
        success_rate: rate(&|r| r.success),
        success_rate_0_5m: rate(&|r| r.success_0_5m),
        success_rate_0_1m: rate(&|r| r.success_0_1m),
        said_succeeded: rate(&|r| r.outcome == "succeeded"),
        wrong_object_rate: rate(&|r| r.wrong_object),
        errors: results.iter().filter(|r| r.outcome == "error").count(),
        mean_dist_m: mean_dist,
        std_dist_m: var.sqrt(),
        max_dist_m: dists.iter().copied().fold(0.0, f64::max),
        mean_steps: mean_of(&ran.iter().map(|r| f64::from(r.steps)).collect::<Vec<_>>()).unwrap_or(0.0),
        asked_m: mean_of(&asked),
        mean_travelled_m: mean_of(&travelled),
        mean_motion_error_m: mean_of(&errors),
        spl: mean_of(&spls),
        spl_tasks: spls.len(),
        mean_path_length_m: mean_of(&paths),
        mean_shortest_path_m: mean_of(&shortest),
    }
}

/// Summarises results per group (in order of first appearance) and overall.
pub fn summarise(results: &[TaskResult]) -> Summary {
    let mut order: Vec<&str> = Vec::new();
    for r in results {
        if !order.contains(&r.group.as_str()) {
            order.push(&r.group);
        }
    }
    let groups = order
        .iter()
        .map(|g| {
            let members: Vec<&TaskResult> = results.iter().filter(|r| r.group == *g).collect();
            group_summary(g, &members)
        })
        .collect();
    let all: Vec<&TaskResult> = results.iter().collect();
    Summary { groups, overall: group_summary("all", &all) }
}

impl Summary {
    /// The summary as a text table: SR (goal region or radius), SR within 0.5 m and 0.1 m, SPL,
    /// the share of episodes that said they succeeded, distances, steps, the mean path travelled
    /// and the mean shortest path, and for pure motion the travelled distance and its error. A
    /// group whose SPL leaves tasks out (a landmark not in the world, a goal that cannot be
    /// reached) says over how many it is.
    pub fn table(&self) -> String {
        let mut out = format!(
            "{:<26} {:>5} {:>6} {:>7} {:>7} {:>6} {:>7} {:>8} {:>7} {:>7} {:>6} {:>7} {:>7} {:>9} {:>8} {:>7}\n",
            "group",
            "tasks",
            "SR",
            "SR@0.5",
            "SR@0.1",
            "SPL",
            "said_ok",
            "dist_m",
            "std_m",
            "max_m",
            "steps",
            "path_m",
            "short_m",
            "travel_m",
            "error_m",
            "wrong"
        );
        let opt = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"));
        for g in self.groups.iter().chain(std::iter::once(&self.overall)) {
            let mut notes = Vec::new();
            if g.errors > 0 {
                notes.push(format!("{} errors", g.errors));
            }
            if g.spl_tasks < g.tasks {
                notes.push(format!("SPL over {} of {}", g.spl_tasks, g.tasks));
            }
            out.push_str(&format!(
                "{:<26} {:>5} {:>5.0}% {:>6.0}% {:>6.0}% {:>6} {:>6.0}% {:>8.3} {:>7.3} {:>7.3} {:>6.1} {:>7} {:>7} {:>9} {:>8} {:>6.0}%{}\n",
                g.group,
                g.tasks,
                100.0 * g.success_rate,
                100.0 * g.success_rate_0_5m,
                100.0 * g.success_rate_0_1m,
                opt(g.spl),
                100.0 * g.said_succeeded,
                g.mean_dist_m,
                g.std_dist_m,
                g.max_dist_m,
                g.mean_steps,
                opt(g.mean_path_length_m),
                opt(g.mean_shortest_path_m),
                opt(g.mean_travelled_m),
                opt(g.mean_motion_error_m),
                100.0 * g.wrong_object_rate,
                if notes.is_empty() { String::new() } else { format!("  ({})", notes.join("; ")) },
            ));
        }
        out
    }
}

fn save(image: &RgbImage, path: &Path) -> Result<(), EvalError> {
    image.save(path).map_err(|source| EvalError::Image { path: path.display().to_string(), source })
}

/// Pixels per cell of the map image.
const MAP_SCALE: u32 = 3;

/// Colour of the trajectory on every picture.
const TRAJECTORY: [u8; 3] = [220, 30, 30];

/// The final map: occupancy (grey unknown, white free, black obstacle) on the left, the semantic
/// labels of the plan's query (label colours, black unobserved) on the right, the trajectory in red
/// on both; one cell is 3 x 3 pixels, rows down, as the map frame has them. A panel on the right
/// has a 1 m scale bar and the legend: the occupancy colours, and the name of every label whose
/// colour is on the map ([`EpisodeRecord::label_names`]).
pub fn write_map_png(path: &Path, record: &EpisodeRecord) -> Result<(), EvalError> {
    let occ = &record.occupancy;
    let (w, h) = (occ.width.max(1), occ.height.max(1));
    let mut left = RgbImage::from_pixel(w, h, Rgb([128, 128, 128]));
    for (i, v) in occ.data.iter().enumerate() {
        let (x, y) = (i as u32 % occ.width.max(1), i as u32 / occ.width.max(1));
        let c = match v {
            Occupancy::Unknown => [128, 128, 128],
            Occupancy::Free => [255, 255, 255],
            Occupancy::Obstacle => [0, 0, 0],
        };
        left.put_pixel(x, y, Rgb(c));
    }
    let mut right = RgbImage::from_pixel(w, h, Rgb(UNOBSERVED_COLOUR));
    if let Some(labels) = &record.labels {
        let sem = semantic_image(labels);
        for (cell, colour) in sem.iter() {
            let (x, y) = (cell.col - occ.origin.col, cell.row - occ.origin.row);
            if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                right.put_pixel(x as u32, y as u32, Rgb(*colour));
            }
        }
    }
    // Before the trajectory is drawn over it, so its red is not taken for a label.
    let labels_legend = semantic_legend(right.pixels().map(|p| p.0), &record.label_names);
    let scale =
        |img: &RgbImage| imageops::resize(img, w * MAP_SCALE, h * MAP_SCALE, imageops::FilterType::Nearest);
    let (mut left, mut right) = (scale(&left), scale(&right));
    let odom_from_world = record.world_from_odom.inverse();
    let to_px = |p: vln_core::Pose2| {
        let in_odom = odom_from_world.compose(p);
        let cell_f = occ.frame.map_from_odom([in_odom.x_m, in_odom.y_m]);
        let res = occ.frame.resolution_m;
        let s = MAP_SCALE as f32;
        (
            (cell_f[0] / res - f64::from(occ.origin.col)) as f32 * s,
            (cell_f[1] / res - f64::from(occ.origin.row)) as f32 * s,
        )
    };
    for img in [&mut left, &mut right] {
        for pair in record.trajectory_in_world.windows(2) {
            draw_line_segment_mut(img, to_px(pair[0]), to_px(pair[1]), Rgb(TRAJECTORY));
        }
    }
    let mut both = RgbImage::from_pixel(left.width() * 2 + 4, left.height(), Rgb([40, 40, 40]));
    imageops::replace(&mut both, &left, 0, 0);
    imageops::replace(&mut both, &right, i64::from(left.width()) + 4, 0);
    let mut legend = vec![LegendEntry::new(Swatch::Heading, "occupancy (left)")];
    legend.extend(occupancy_legend());
    legend.push(LegendEntry::new(Swatch::Line(TRAJECTORY), "trajectory"));
    legend.push(LegendEntry::new(Swatch::Heading, "labels (right)"));
    legend.extend(labels_legend);
    let px_per_m = f64::from(MAP_SCALE) / occ.frame.resolution_m;
    save(&with_panel(&both, Some(px_per_m), &legend)?, path)
}

/// A box seen from above: centre and size (metres), yaw (radians), colour.
type Footprint = ([f64; 2], [f64; 2], f64, [u8; 3]);

/// Pixels per metre of the trajectory image.
pub const WORLD_PX_PER_M: f64 = 60.0;

/// Blue of the goal: its point, its region's shading and outline.
const GOAL: [u8; 3] = [30, 60, 220];
/// Orange of the checkpoints' regions.
const CHECKPOINT: [u8; 3] = [240, 140, 0];
/// How much of the goal's blue the shading of its region mixes into the floor.
const REGION_ALPHA: f64 = 0.35;

/// The shaded region: the floor mixed with a translucent blue.
fn tint(floor: [u8; 3]) -> [u8; 3] {
    let mix =
        |f: u8, g: u8| (f64::from(f) * (1.0 - REGION_ALPHA) + f64::from(g) * REGION_ALPHA).round() as u8;
    [mix(floor[0], GOAL[0]), mix(floor[1], GOAL[1]), mix(floor[2], GOAL[2])]
}

/// Which pixels of a `w` x `h` picture of `world` have their centre in `region`.
fn region_mask(world: &World, w: u32, h: u32, region: &GoalRegion) -> Vec<bool> {
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let p = [
                (f64::from(x) + 0.5) / WORLD_PX_PER_M,
                world.size_m[1] - (f64::from(y) + 0.5) / WORLD_PX_PER_M,
            ];
            region.contains(p)
        })
        .collect()
}

/// Colours the edge of a mask, 2 pixels wide (pixels in it with a pixel out of it within 1).
fn outline(img: &mut RgbImage, mask: &[bool], colour: [u8; 3]) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let inside = |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && mask[(y * w + x) as usize];
    for y in 0..h {
        for x in 0..w {
            let near_edge = (-1..=1).any(|dy| (-1..=1).any(|dx| !inside(x + dx, y + dy)));
            if inside(x, y) && near_edge {
                img.put_pixel(x as u32, y as u32, Rgb(colour));
            }
        }
    }
}

/// The world seen from above (floor, walls, objects in their colours; north up, 60 px per metre)
/// with the task's goal region shaded translucent blue over the floor (for a task without a region,
/// the disc of `success_radius_m` around the point goal), the regions of its checkpoints outlined in
/// orange, the point goal (blue dot), the true trajectory (red), the start (green) and the final
/// position (black). A panel on the right has a 1 m scale bar and the legend; the world keeps its
/// pixels at the top left (x = metres east * 60, y = (world height - metres north) * 60).
pub fn write_trajectory_png(
    path: &Path,
    world: &World,
    task: &Task,
    success_radius_m: f64,
    trajectory_in_world: &[Pose2],
) -> Result<(), EvalError> {
    let w = ((world.size_m[0] * WORLD_PX_PER_M).ceil() as u32).max(1);
    let h = ((world.size_m[1] * WORLD_PX_PER_M).ceil() as u32).max(1);
    let mut img = RgbImage::from_pixel(w, h, Rgb(world.floor_colour));
    let px =
        |p: [f64; 2]| ((p[0] * WORLD_PX_PER_M) as f32, ((world.size_m[1] - p[1]) * WORLD_PX_PER_M) as f32);
    let ipx = |p: [f64; 2]| {
        let (x, y) = px(p);
        Point::new(x.round() as i32, y.round() as i32)
    };
    // Shaded first, so walls and objects are drawn over it: the shading is on the floor only.
    let region =
        task.region.clone().unwrap_or(GoalRegion::Disc { centre: task.goal, radius_m: success_radius_m });
    let goal_mask = region_mask(world, w, h, &region);
    let shade = Rgb(tint(world.floor_colour));
    for (pixel, _) in img.pixels_mut().zip(&goal_mask).filter(|(_, &inside)| inside) {
        *pixel = shade;
    }
    let mut boxes: Vec<Footprint> = world
        .walls
        .iter()
        .map(|wall| {
            let (c, size, yaw) = wall.as_box(world.wall_height_m);
            (c, [size[0], size[1]], yaw, wall.colour)
        })
        .collect();
    for object in &world.objects {
        match object.shape {
            Shape::Box { size_m, yaw_rad } => {
                boxes.push((object.centre_m, [size_m[0], size_m[1]], yaw_rad, object.colour))
            }
            Shape::Cylinder { radius_m, .. } => {
                let (x, y) = px(object.centre_m);
                let r = (radius_m * WORLD_PX_PER_M).round() as i32;
                draw_filled_circle_mut(&mut img, (x.round() as i32, y.round() as i32), r, Rgb(object.colour));
            }
        }
    }
    for (c, size, yaw, colour) in boxes {
        let (s, co) = yaw.sin_cos();
        let (hx, hy) = (size[0] / 2.0, size[1] / 2.0);
        let mut corners: Vec<Point<i32>> = [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)]
            .iter()
            .map(|&(x, y)| ipx([c[0] + co * x - s * y, c[1] + s * x + co * y]))
            .collect();
        corners.dedup();
        if corners.len() >= 3 && corners.first() != corners.last() {
            draw_polygon_mut(&mut img, &corners, Rgb(colour));
        }
    }
    let border = Rgb(world.wall_colour);
    let (wf, hf) = (w as f32 - 1.0, h as f32 - 1.0);
    for (a, b) in
        [((0.0, 0.0), (wf, 0.0)), ((wf, 0.0), (wf, hf)), ((wf, hf), (0.0, hf)), ((0.0, hf), (0.0, 0.0))]
    {
        draw_line_segment_mut(&mut img, a, b, border);
    }
    outline(&mut img, &goal_mask, GOAL);
    for checkpoint in &task.checkpoints {
        outline(&mut img, &region_mask(world, w, h, &checkpoint.region), CHECKPOINT);
    }
    let (gx, gy) = px(task.goal);
    draw_filled_circle_mut(&mut img, (gx.round() as i32, gy.round() as i32), 4, Rgb(GOAL));
    for pair in trajectory_in_world.windows(2) {
        draw_line_segment_mut(
            &mut img,
            px([pair[0].x_m, pair[0].y_m]),
            px([pair[1].x_m, pair[1].y_m]),
            Rgb(TRAJECTORY),
        );
    }
    if let (Some(first), Some(last)) = (trajectory_in_world.first(), trajectory_in_world.last()) {
        let (sx, sy) = px([first.x_m, first.y_m]);
        draw_filled_circle_mut(&mut img, (sx.round() as i32, sy.round() as i32), 5, Rgb([30, 170, 30]));
        let (fx, fy) = px([last.x_m, last.y_m]);
        draw_filled_circle_mut(&mut img, (fx.round() as i32, fy.round() as i32), 4, Rgb([0, 0, 0]));
    }
    let region_text = match &task.region {
        Some(GoalRegion::Beside { object, .. }) => format!("goal region (beside {object})"),
        Some(GoalRegion::Near { object, .. }) => format!("goal region (near {object})"),
        Some(GoalRegion::Between { objects: [a, b], .. }) => format!("goal region (between {a}, {b})"),
        Some(GoalRegion::Disc { radius_m, .. }) => format!("goal region ({radius_m:.2} m disc)"),
        Some(GoalRegion::Absent { object }) => format!("no {object} in the world: the goal is a refusal"),
        None => format!("success radius {success_radius_m:.2} m"),
    };
    let mut legend = vec![
        LegendEntry::new(Swatch::Dot([30, 170, 30]), "start"),
        LegendEntry::new(Swatch::Dot([0, 0, 0]), "stop"),
        LegendEntry::new(Swatch::Line(TRAJECTORY), "trajectory (true)"),
        LegendEntry::new(Swatch::Dot(GOAL), "point goal"),
        LegendEntry::new(Swatch::Fill(tint(world.floor_colour)), region_text),
    ];
    legend.extend(task.checkpoints.iter().map(|c| {
        LegendEntry::new(Swatch::Outline(CHECKPOINT), format!("checkpoint, step {}", c.after_step + 1))
    }));
    save(&with_panel(&img, Some(WORLD_PX_PER_M), &legend)?, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(group: &str, dist: f64, steps: u32) -> TaskResult {
        TaskResult::sample(&format!("{group}-{dist}"), group, dist, steps, dist <= 1.0)
    }

    #[test]
    fn the_trajectory_picture_shades_the_goal_region_and_outlines_checkpoints() {
        let world = World::from_yaml_str(
            "name: t\nsize: [4.0, 3.0]\nwall_height: 2.5\nfloor_colour: [170, 160, 150]\n\
             wall_colour: [225, 225, 220]\nwalls: []\nobjects:\n  - {label: chair, shape: box, centre: [2.0, 1.5], \
             size: [0.5, 0.5, 0.9], colour: [40, 150, 60]}\n",
        )
        .unwrap();
        let footprint = crate::score::Footprint::Box { centre: [2.0, 1.5], size: [0.5, 0.5], yaw_deg: 0.0 };
        let beside =
            |dir: [f64; 2]| GoalRegion::Beside { object: "chair".into(), footprint, dir, reach_m: 0.6 };
        let task = Task {
            id: "t-1".into(),
            instruction: "Go to the left side of the chair.".into(),
            start: [0.5, 1.5, 0.0],
            goal: [2.0, 2.1],
            region: Some(beside([0.0, 1.0])),
            checkpoints: vec![crate::score::Checkpoint { after_step: 0, region: beside([0.0, -1.0]) }],
            success_radius_m: None,
            distance_m: None,
            max_steps: None,
            seed: None,
            group: None,
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t_trajectory.png");
        let trajectory = [Pose2::new(0.5, 1.5, 0.0), Pose2::new(1.0, 1.5, 0.0), Pose2::new(1.5, 2.0, 0.0)];
        write_trajectory_png(&path, &world, &task, 1.0, &trajectory).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert!(img.width() > 240 && img.height() >= 180, "the world (240 x 180) and the legend's panel");
        let at = |x: f64, y: f64| img.get_pixel((x * 60.0) as u32, ((3.0 - y) * 60.0) as u32).0;
        let floor = [170, 160, 150];
        let inside = at(2.1, 2.0);
        assert!(inside != floor && inside[2] > floor[2] && inside[0] < floor[0], "tinted blue: {inside:?}");
        assert_eq!(at(3.5, 0.5), floor, "far from every region");
        assert_eq!(at(2.1, 1.0), floor, "the checkpoint's region is outlined, not shaded");
        assert_eq!(at(2.0, 1.5), [40, 150, 60], "the chair is drawn over the shading");
        // the checkpoint's outline: orange at its far edge, 0.6 m below the chair's
        let edge = (0..30).map(|dy| at(2.0, 0.65 + f64::from(dy) / 600.0)).any(|c| c == CHECKPOINT);
        assert!(edge, "the checkpoint region is outlined");
        // without a region, the success radius is the shaded disc
        let disc = Task { region: None, checkpoints: Vec::new(), ..task };
        write_trajectory_png(&path, &world, &disc, 0.3, &trajectory).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        let at = |x: f64, y: f64| img.get_pixel((x * 60.0) as u32, ((3.0 - y) * 60.0) as u32).0;
        assert_ne!(at(2.1, 2.2), floor);
        assert_eq!(at(2.0, 2.5), floor, "0.4 m from the goal, outside the 0.3 m disc");
    }

    #[test]
    fn groups_keep_their_order_and_rates_count_successes() {
        let results = vec![result("b", 0.2, 10), result("a", 0.8, 20), result("b", 1.4, 30)];
        let s = summarise(&results);
        assert_eq!(s.groups.iter().map(|g| g.group.as_str()).collect::<Vec<_>>(), ["b", "a"]);
        let b = &s.groups[0];
        assert_eq!(b.tasks, 2);
        assert!((b.success_rate - 0.5).abs() < 1e-12);
        assert!((b.mean_dist_m - 0.8).abs() < 1e-12);
        assert!((b.std_dist_m - 0.6).abs() < 1e-12);
        assert!((b.mean_steps - 20.0).abs() < 1e-12);
        assert!((s.overall.success_rate_0_5m - 1.0 / 3.0).abs() < 1e-12);
        assert!(s.table().lines().count() == 4 && s.table().contains("SR@0.5"));
        assert_eq!(b.asked_m, None);
    }

    #[test]
    fn spl_and_path_lengths_average_over_the_tasks_that_have_them() {
        let mut a = result("landmark", 0.2, 10);
        (a.spl, a.path_length_m, a.shortest_path_m) = (Some(0.8), Some(2.5), Some(2.0));
        let mut b = result("landmark", 1.4, 10);
        (b.spl, b.path_length_m, b.shortest_path_m) = (Some(0.0), Some(1.5), Some(3.0));
        // an absent landmark: no shortest path, no SPL
        let mut absent = result("landmark", 0.0, 4);
        absent.path_length_m = Some(0.0);
        let s = summarise(&[a, b, absent]);
        let g = &s.groups[0];
        assert_eq!((g.tasks, g.spl_tasks), (3, 2));
        assert!((g.spl.unwrap() - 0.4).abs() < 1e-12);
        assert!((g.mean_path_length_m.unwrap() - 4.0 / 3.0).abs() < 1e-12);
        assert!((g.mean_shortest_path_m.unwrap() - 2.5).abs() < 1e-12);
        let table = s.table();
        assert!(
            table.contains(" SPL ") && table.contains(" 0.400 ") && table.contains("(SPL over 2 of 3)"),
            "{table}"
        );
        // old summaries without the fields still read
        let mut old = serde_json::to_value(g).unwrap();
        for field in ["spl", "spl_tasks", "mean_path_length_m", "mean_shortest_path_m"] {
            old.as_object_mut().unwrap().remove(field);
        }
        let read: GroupSummary = serde_json::from_value(old).unwrap();
        assert_eq!((read.spl, read.spl_tasks), (None, 0));
        let mut old = serde_json::to_value(result("landmark", 0.2, 10)).unwrap();
        for field in ["spl", "path_length_m", "shortest_path_m"] {
            old.as_object_mut().unwrap().remove(field).unwrap();
        }
        let read: TaskResult = serde_json::from_value(old).unwrap();
        assert_eq!((read.spl, read.path_length_m, read.shortest_path_m), (None, None, None));
    }

    #[test]
    fn pure_motion_reports_travelled_distance_and_errors_count_as_failures() {
        let mut a = result("pure", 0.05, 4);
        a.asked_m = Some(1.0);
        a.travelled_m = Some(0.9);
        let mut b = result("pure", 0.3, 4);
        b.asked_m = Some(1.0);
        b.travelled_m = Some(1.2);
        let mut failed = result("pure", f64::NAN, 0);
        failed.outcome = "error".into();
        failed.success = false;
        failed.success_0_5m = false;
        failed.success_0_1m = false;
        let s = summarise(&[a, b, failed]);
        let g = &s.groups[0];
        assert_eq!((g.tasks, g.errors), (3, 1));
        assert!((g.success_rate - 2.0 / 3.0).abs() < 1e-12);
        assert!((g.mean_travelled_m.unwrap() - 1.05).abs() < 1e-12);
        assert!((g.mean_motion_error_m.unwrap() - 0.15).abs() < 1e-12);
        assert!((g.mean_dist_m - 0.175).abs() < 1e-12, "errors have no distance");
        assert!(s.table().contains("(1 errors; SPL over 0 of 3)"), "{}", s.table());
    }
}
