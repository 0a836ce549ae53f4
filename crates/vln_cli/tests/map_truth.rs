//! `vln map --truth` on the lab fixture bags (ground-truth semantics, true pose, so the map frame is
//! the world frame of `tests/data/bags/lab_objects.yaml`): the report gives the figures the
//! `where_is` test measures (map_where_is.rs), and the same figures this test works out on its own
//! from `--where-is` of the same run, so the report cannot drift from the localizer's answer.
//! `truth.png` draws the footprints where the map has the objects; a bad objects file is an error
//! naming the file.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers panic on purpose

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use vln_core::{Cell, Occupancy};
use vln_mapper::VlMap;
use vln_testkit::repo_root;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

/// The margin `vln map` uses by default (`--truth-margin-m`), given explicitly so the test's own
/// figures use the same one.
const MARGIN_M: f64 = 0.3;

fn objects_file() -> PathBuf {
    repo_root().join("tests/data/bags/lab_objects.yaml")
}

/// An object of the truth file, read here without `vln`'s parser.
#[derive(Debug, Clone)]
struct Object {
    label: String,
    centre: [f64; 2],
    /// Half sides and yaw (radians) of a box, or `None` for a circle.
    half_and_yaw: Option<([f64; 2], f64)>,
    radius: f64,
}

impl Object {
    /// Distance from `p` to the footprint (0 inside).
    fn distance(&self, p: [f64; 2]) -> f64 {
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        match self.half_and_yaw {
            Some((half, yaw)) => {
                // The point in the box's axes, then its distance to the clamped point.
                let (along, across) = (dx * yaw.cos() + dy * yaw.sin(), -dx * yaw.sin() + dy * yaw.cos());
                let (cx, cy) = (along.clamp(-half[0], half[0]), across.clamp(-half[1], half[1]));
                (along - cx).hypot(across - cy)
            }
            None => (dx.hypot(dy) - self.radius).max(0.0),
        }
    }
}

fn objects() -> Vec<Object> {
    let text = std::fs::read_to_string(objects_file()).unwrap();
    let file: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let pair = |v: &serde_yaml::Value| [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()];
    file["objects"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|o| {
            let half_and_yaw = o.get("size").map(|s| {
                let size = pair(s);
                (
                    [size[0] / 2.0, size[1] / 2.0],
                    o.get("yaw_deg").map_or(0.0, |y| y.as_f64().unwrap()).to_radians(),
                )
            });
            Object {
                label: o["label"].as_str().unwrap().to_string(),
                centre: pair(&o["centre"]),
                half_and_yaw,
                radius: o.get("radius").map_or(0.0, |r| r.as_f64().unwrap()),
            }
        })
        .collect()
}

fn labels(objects: &[Object]) -> Vec<String> {
    let mut labels: Vec<String> = Vec::new();
    for o in objects {
        if !labels.contains(&o.label) {
            labels.push(o.label.clone());
        }
    }
    labels
}

fn run_vln_map(bag: &str, out_dir: &Path, extra: &[&str]) -> Output {
    std::fs::create_dir_all(out_dir).unwrap();
    let config = out_dir.join("mapper.yaml");
    let model = repo_root().join("models/generated/text_encoder.onnx");
    std::fs::write(&config, format!("text_encoder:\n  model_path: {}\n", model.display())).unwrap();
    Command::new(VLN)
        .args(["map", "--bag"])
        .arg(repo_root().join("tests/data/bags").join(bag))
        .arg("--out")
        .arg(out_dir)
        .arg("--config")
        .arg(&config)
        .args(["--encoder", "ground_truth", "--pose-topic", "/vln/sim/ground_truth"])
        .args(extra)
        .output()
        .unwrap()
}

/// `vln map --truth` with `--where-is` for every label of the file, in one run; the summary.
fn vln_map_truth(bag: &str, out_dir: &Path) -> serde_json::Value {
    let file = objects_file();
    let margin = MARGIN_M.to_string();
    let mut extra = vec!["--truth", file.to_str().unwrap(), "--truth-margin-m", margin.as_str()];
    let labels = labels(&objects());
    for label in &labels {
        extra.extend(["--where-is", label.as_str()]);
    }
    let out = run_vln_map(bag, out_dir, &extra);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "vln map failed: {stderr}");
    // The table for a person is on stderr, one row per label.
    assert!(stderr.contains("labels found"), "no truth table on stderr: {stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["frames_used"].as_u64().unwrap() > 15, "{summary}");
    assert_eq!(summary["truth"]["labels"].as_array().unwrap().len(), labels.len(), "{}", summary["truth"]);
    summary
}

/// Per label: cluster count, centre error per object (file order), wrong clusters.
type Figures = Vec<(String, usize, Vec<Option<f64>>, usize)>;

/// The figures of the summary's `"truth"`.
fn reported(summary: &serde_json::Value) -> Figures {
    summary["truth"]["labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            let errors =
                l["objects"].as_array().unwrap().iter().map(|o| o["centre_error_m"].as_f64()).collect();
            assert_eq!(l["found"].as_bool().unwrap(), l["clusters"].as_u64().unwrap() > 0, "{l}");
            (
                l["label"].as_str().unwrap().to_string(),
                l["clusters"].as_u64().unwrap() as usize,
                errors,
                l["wrong_clusters"].as_u64().unwrap() as usize,
            )
        })
        .collect()
}

/// The same figures worked out here from the `--where-is` answer and the file.
fn from_where_is(summary: &serde_json::Value, objects: &[Object]) -> Figures {
    labels(objects)
        .into_iter()
        .map(|label| {
            let centres: Vec<[f64; 2]> = summary["landmarks"][&label]
                .as_array()
                .unwrap_or_else(|| panic!("no --where-is answer for {label}"))
                .iter()
                .map(|c| {
                    [c["centre_in_odom_m"][0].as_f64().unwrap(), c["centre_in_odom_m"][1].as_f64().unwrap()]
                })
                .collect();
            let mine: Vec<&Object> = objects.iter().filter(|o| o.label == label).collect();
            let errors = mine
                .iter()
                .map(|o| {
                    centres
                        .iter()
                        .map(|c| (c[0] - o.centre[0]).hypot(c[1] - o.centre[1]))
                        .min_by(f64::total_cmp)
                })
                .collect();
            let wrong = centres.iter().filter(|c| mine.iter().all(|o| o.distance(**c) > MARGIN_M)).count();
            (label, centres.len(), errors, wrong)
        })
        .collect()
}

fn assert_same(reported: &Figures, expected: &Figures) {
    assert_eq!(reported.len(), expected.len());
    for (r, e) in reported.iter().zip(expected) {
        assert_eq!((&r.0, r.1, r.3), (&e.0, e.1, e.3), "report {r:?}, from --where-is {e:?}");
        assert_eq!(r.2.len(), e.2.len(), "{r:?} vs {e:?}");
        for (a, b) in r.2.iter().zip(&e.2) {
            match (a, b) {
                (Some(a), Some(b)) => assert!((a - b).abs() < 1e-9, "{r:?} vs {e:?}"),
                (None, None) => {}
                _ => panic!("report {r:?}, from --where-is {e:?}"),
            }
        }
    }
}

fn figures_of<'a>(figures: &'a Figures, label: &str) -> &'a (String, usize, Vec<Option<f64>>, usize) {
    figures.iter().find(|f| f.0 == label).unwrap_or_else(|| panic!("{label} not in the report: {figures:?}"))
}

/// The pixels (= cells from the grid's origin) whose cell centre lies within `reach_m` of
/// `object`'s footprint (0: in it).
fn footprint_pixels(map: &VlMap, object: &Object, reach_m: f64) -> Vec<(u32, u32)> {
    let grid = map.occupancy_grid();
    (0..grid.height)
        .flat_map(|y| (0..grid.width).map(move |x| (x, y)))
        .filter(|&(x, y)| {
            let cell = Cell { col: grid.origin.col + x as i32, row: grid.origin.row + y as i32 };
            object.distance(grid.frame.cell_centre_in_odom(cell)) <= reach_m
        })
        .collect()
}

#[test]
fn on_the_corner_bag_the_report_matches_where_is_and_the_picture_draws_the_objects_where_they_are() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let summary = vln_map_truth("lab_corner.bag", &out_dir);
    let objects = objects();
    let figures = reported(&summary);
    assert_same(&figures, &from_where_is(&summary, &objects));
    // The where_is test's figures: each of these within 0.3 m, and no cluster elsewhere.
    for label in ["box", "counter", "green chair", "red chair"] {
        let (_, clusters, errors, wrong) = figures_of(&figures, label);
        assert_eq!(errors.len(), 1, "{label}");
        let e = errors[0].unwrap_or_else(|| panic!("{label} not found: {}", summary["truth"]));
        assert!(e < 0.3, "{label}: {e:.2} m from its centre: {}", summary["truth"]);
        // One cluster, or two: with clusters of 10 cells accepted (the depth filter leaves a face
        // one cell thick) a stretch of a chair's face seen apart from the rest can be its own;
        // none lies elsewhere.
        assert!((1..=2).contains(clusters) && *wrong == 0, "{label}: {}", summary["truth"]);
    }
    let s = &summary["truth"]["summary"];
    let found = figures.iter().filter(|f| f.1 > 0).count();
    assert_eq!(s["labels_found"].as_u64().unwrap() as usize, found, "{s}");
    assert_eq!(s["labels_total"].as_u64().unwrap() as usize, labels(&objects).len(), "{s}");
    let errors: Vec<f64> = figures.iter().flat_map(|f| f.2.iter().flatten().copied()).collect();
    let max = errors.iter().copied().fold(0.0, f64::max);
    assert!((s["max_centre_error_m"].as_f64().unwrap() - max).abs() < 1e-9, "{s}");
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    assert!((s["mean_centre_error_m"].as_f64().unwrap() - mean).abs() < 1e-9, "{s}");
    assert!(summary["files"].as_array().unwrap().iter().any(|f| f == "truth.png"), "{summary}");

    // The map's frame is the file's: the counter's and the box's footprints hold the obstacle
    // cells of their faces and no free floor. A face's points lie in the cell its plane crosses,
    // whose centre may be just outside the footprint: obstacles are counted up to a cell out.
    let map = VlMap::load(&out_dir.join("map.vlmap")).unwrap();
    let grid = map.occupancy_grid();
    let truth_png = image::open(out_dir.join("truth.png")).unwrap().to_rgb8();
    let plain = image::open(out_dir.join("semantic.png")).unwrap().to_rgb8();
    assert!(
        truth_png.width() > grid.width + 100 && truth_png.height() >= grid.height,
        "truth.png {}x{} for a {}x{} map: the map and a panel",
        truth_png.width(),
        truth_png.height(),
        grid.width,
        grid.height
    );
    for label in ["counter", "box"] {
        let object = objects.iter().find(|o| o.label == label).unwrap();
        let pixels = footprint_pixels(&map, object, 0.0);
        let occupancy = |&(x, y): &(u32, u32)| grid.data[(y * grid.width + x) as usize];
        let near = footprint_pixels(&map, object, grid.frame.resolution_m);
        let obstacles = near.iter().filter(|p| occupancy(p) == Occupancy::Obstacle).count();
        let free = pixels.iter().filter(|p| occupancy(p) == Occupancy::Free).count();
        assert!(
            obstacles >= 10 && obstacles > 3 * free,
            "{label}: {obstacles} obstacle, {free} free cells in its footprint"
        );
        // Its outline (footprint pixels with a 4-neighbour outside) is drawn over the picture.
        let inside: std::collections::HashSet<(u32, u32)> = pixels.iter().copied().collect();
        let outline: Vec<(u32, u32)> = pixels
            .iter()
            .copied()
            .filter(|&(x, y)| {
                [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)]
                    .iter()
                    .any(|n| !inside.contains(n))
            })
            .collect();
        let changed =
            outline.iter().filter(|&&(x, y)| truth_png.get_pixel(x, y) != plain.get_pixel(x, y)).count();
        assert!(
            changed * 100 >= outline.len() * 95 && !outline.is_empty(),
            "{label}: {changed} of {} outline pixels drawn",
            outline.len()
        );
        // In one colour, the object's: not other drawing that happens to cross it.
        let mut colours: std::collections::HashMap<[u8; 3], usize> = std::collections::HashMap::new();
        for &(x, y) in &outline {
            *colours.entry(truth_png.get_pixel(x, y).0).or_insert(0) += 1;
        }
        let most = colours.values().copied().max().unwrap_or(0);
        assert!(most * 100 >= outline.len() * 90, "{label}: outline colours {colours:?}");
    }
}

#[test]
fn on_the_spin_bag_the_hidden_red_chair_is_not_found_and_the_rest_matches_where_is() {
    let dir = tempfile::tempdir().unwrap();
    let summary = vln_map_truth("lab_spin.bag", &dir.path().join("out"));
    let figures = reported(&summary);
    assert_same(&figures, &from_where_is(&summary, &objects()));
    for label in ["green chair", "box"] {
        let (_, _, errors, wrong) = figures_of(&figures, label);
        let e = errors[0].unwrap_or_else(|| panic!("{label} not found: {}", summary["truth"]));
        assert!(e < 0.3, "{label}: {e:.2} m from its centre: {}", summary["truth"]);
        assert_eq!(*wrong, 0, "{label}: {}", summary["truth"]);
    }
    // The green chair hides the red one from the lab centre: not found is the right answer.
    let (_, clusters, errors, _) = figures_of(&figures, "red chair");
    assert_eq!((*clusters, errors.as_slice()), (0, [None].as_slice()), "{}", summary["truth"]);
    let red =
        summary["truth"]["labels"].as_array().unwrap().iter().find(|l| l["label"] == "red chair").unwrap();
    assert_eq!(red["found"], false, "{red}");
}

#[test]
fn a_malformed_objects_file_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "unknown_field.yaml",
            "objects:\n  - {label: box, centre: [1, 2], radius: 0.3, colour: [1, 2, 3]}\n",
            "colour",
        ),
        ("no_label.yaml", "objects:\n  - {centre: [1, 2], radius: 0.3}\n", "label"),
    ];
    for (name, text, field) in cases {
        let file = dir.path().join(name);
        std::fs::write(&file, text).unwrap();
        let out = run_vln_map("lab_spin.bag", &dir.path().join("out"), &["--truth", file.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{name} was accepted: {stderr}");
        assert!(
            stderr.contains(name) && stderr.contains(field),
            "{name}: the error should name the file and {field}: {stderr}"
        );
        assert!(out.stdout.is_empty(), "{name}: no summary for a refused run");
    }
}

#[test]
fn the_fixture_objects_file_is_the_lab_world_s_footprints() {
    // The objects file is written by hand (as a user would): it must not drift from the world.
    let world = vln_sim::World::from_path(&repo_root().join("config/worlds/lab.yaml")).unwrap();
    let text = std::fs::read_to_string(repo_root().join("tests/data/bags/lab_objects.yaml")).unwrap();
    let file: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let objects = file["objects"].as_sequence().unwrap();
    assert_eq!(objects.len(), world.objects.len());
    for (o, w) in objects.iter().zip(&world.objects) {
        assert_eq!(o["label"].as_str().unwrap(), w.label);
        let centre = [o["centre"][0].as_f64().unwrap(), o["centre"][1].as_f64().unwrap()];
        assert_eq!(centre, w.centre_m, "{}", w.label);
        match w.shape {
            vln_sim::Shape::Box { size_m, yaw_rad } => {
                let size = [o["size"][0].as_f64().unwrap(), o["size"][1].as_f64().unwrap()];
                assert_eq!(size, [size_m[0], size_m[1]], "{}", w.label);
                let yaw = o["yaw_deg"].as_f64().unwrap_or(0.0);
                assert!((yaw.to_radians() - yaw_rad).abs() < 1e-9, "{}", w.label);
            }
            vln_sim::Shape::Cylinder { radius_m, .. } => {
                assert_eq!(o["radius"].as_f64().unwrap(), radius_m, "{}", w.label);
            }
        }
    }
}
