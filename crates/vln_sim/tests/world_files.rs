//! World files: the shipped rooms load, and bad files fail with errors naming the line and field.

// Test helpers outside #[test] functions may unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use vln_sim::{SimError, World};

fn worlds_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds")
}

const GOOD: &str = "name: test
size: [6.0, 4.0]
wall_height: 2.5
floor_colour: [170, 160, 150]
wall_colour: [225, 225, 220]
objects:
  - {label: green chair, shape: box, centre: [2.0, 3.0], size: [0.5, 0.5, 0.9], yaw_deg: 0, colour: [40, 150, 60]}
  - {label: trash can, shape: cylinder, centre: [5.5, 1.0], radius: 0.2, height: 0.6, colour: [90, 90, 90]}
";

#[test]
fn shipped_worlds_load_and_differ() {
    let mut names = Vec::new();
    let mut label_sets = Vec::new();
    let files = [
        "lab.yaml",
        "living_room.yaml",
        "office.yaml",
        "den.yaml",
        "house_a.yaml",
        "apartment_b.yaml",
        "office_c.yaml",
        "two_rooms.yaml",
    ];
    for file in files {
        let world = World::from_path(&worlds_dir().join(file)).unwrap();
        assert!(world.objects.len() >= 8, "{file}: only {} objects", world.objects.len());
        names.push(world.name.clone());
        let mut labels: Vec<String> = world.objects.iter().map(|o| o.label.clone()).collect();
        labels.sort();
        labels.dedup();
        label_sets.push(labels);
    }
    assert_eq!(
        names,
        ["lab", "living_room", "office", "den", "house_a", "apartment_b", "office_c", "two_rooms"]
    );
    for i in 0..label_sets.len() {
        for j in i + 1..label_sets.len() {
            assert_ne!(label_sets[i], label_sets[j], "{} and {}", files[i], files[j]);
        }
    }
}

#[test]
fn the_multi_room_worlds_have_rooms_behind_walls() {
    // 60-120 m^2, several interior walls (the rooms), every object inside.
    for file in ["house_a.yaml", "apartment_b.yaml", "office_c.yaml"] {
        let world = World::from_path(&worlds_dir().join(file)).unwrap();
        let area = world.size_m[0] * world.size_m[1];
        assert!((60.0..=120.0).contains(&area), "{file}: {area} m^2");
        assert!(world.walls.len() >= 4, "{file}: {} walls", world.walls.len());
        assert!(world.objects.len() >= 25, "{file}: {} objects", world.objects.len());
    }
}

#[test]
fn lab_has_the_papers_landmarks() {
    let lab = World::from_path(&worlds_dir().join("lab.yaml")).unwrap();
    assert_eq!(lab.size_m, [8.0, 6.0]);
    let (_, green) = lab.find_object("green chair").unwrap();
    let (_, red) = lab.find_object("red chair").unwrap();
    // The robot starts at the centre facing +x: the red chair is ahead of (beyond) the green one.
    assert!(red.centre_m[0] > green.centre_m[0] + 0.5, "{:?} vs {:?}", red.centre_m, green.centre_m);
    assert!(green.centre_m[0] > 4.0);
    for label in ["box", "counter"] {
        assert!(lab.find_object(label).is_some(), "no {label}");
    }
    assert_eq!(green.colour, [40, 150, 60]);
}

#[test]
fn good_world_parses_with_defaults() {
    let world = World::from_yaml_str(GOOD).unwrap();
    assert_eq!(world.objects.len(), 2);
    assert!(world.walls.is_empty());
    assert_eq!(world.label_of(vln_sim::FIRST_OBJECT_ID + 1), Some("trash can"));
    assert_eq!(world.label_of(vln_sim::LABEL_FLOOR), Some("floor"));
    assert_eq!(world.label_of(200), None);
}

#[test]
fn unknown_field_names_field_and_line() {
    let bad = GOOD.replace("yaw_deg: 0, colour", "yaw_deg: 0, colr");
    let err = World::from_yaml_str(&bad).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("colr"), "{msg}");
    match err {
        SimError::WorldSyntax { line, .. } => assert_eq!(line, Some(7), "{msg}"),
        other => panic!("wrong error {other:?}"),
    }
    let bad_top = GOOD.replace("wall_height", "wall_heigth");
    let msg = World::from_yaml_str(&bad_top).unwrap_err().to_string();
    assert!(msg.contains("wall_heigth") && msg.contains("line 3"), "{msg}");
}

#[test]
fn unknown_shape_is_rejected() {
    let bad = GOOD.replace("shape: cylinder", "shape: sphere");
    let msg = World::from_yaml_str(&bad).unwrap_err().to_string();
    assert!(msg.contains("sphere") && msg.contains("line 8"), "{msg}");
}

#[test]
fn object_outside_room_names_object_and_line() {
    let bad = GOOD.replace("centre: [5.5, 1.0]", "centre: [5.9, 1.0]");
    let err = World::from_yaml_str(&bad).unwrap_err();
    let msg = err.to_string();
    match &err {
        SimError::WorldInvalid { line, field, .. } => {
            assert_eq!(*line, Some(8), "{msg}");
            assert!(field.contains("objects[1]") && field.contains("trash can"), "{msg}");
        }
        other => panic!("wrong error {other:?}"),
    }
    assert!(msg.contains("outside the room"), "{msg}");
}

#[test]
fn bad_sizes_and_missing_fields_are_rejected() {
    let cases = [
        (GOOD.replace("size: [0.5, 0.5, 0.9]", "size: [0.5, -0.5, 0.9]"), "objects[0].size"),
        (GOOD.replace("radius: 0.2, ", ""), "objects[1].radius"),
        (GOOD.replace("size: [0.5, 0.5, 0.9], ", ""), "objects[0].size"),
        (GOOD.replace("size: [6.0, 4.0]", "size: [6.0, 0.0]"), "size"),
        (GOOD.replace("height: 0.6", "height: 3.6"), "objects[1].size"),
        (
            GOOD.replace("objects:", "walls:\n  - {from: [1, 1], to: [1, 1], thickness: 0.1}\nobjects:"),
            "walls[0].to",
        ),
        (
            GOOD.replace("objects:", "walls:\n  - {from: [1, 1], to: [9, 1], thickness: 0.1}\nobjects:"),
            "walls[0].to",
        ),
    ];
    for (text, field_wanted) in cases {
        match World::from_yaml_str(&text) {
            Err(SimError::WorldInvalid { field, .. }) => {
                assert!(field.starts_with(field_wanted), "wanted {field_wanted}, got {field}")
            }
            other => panic!("wanted an invalid-world error for {field_wanted}, got {other:?}"),
        }
    }
    // Wrong types are syntax errors with a line.
    let msg = World::from_yaml_str(&GOOD.replace("radius: 0.2", "radius: wide")).unwrap_err().to_string();
    assert!(msg.contains("line 8"), "{msg}");
}

#[test]
fn file_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("broken.yaml");
    std::fs::write(&path, GOOD.replace("label: green chair", "lable: green chair")).unwrap();
    let msg = World::from_path(&path).unwrap_err().to_string();
    assert!(msg.contains("broken.yaml") && msg.contains("lable") && msg.contains("line 7"), "{msg}");
    let missing = World::from_path(&dir.path().join("nope.yaml")).unwrap_err();
    assert!(matches!(missing, SimError::Io { .. }));
}
