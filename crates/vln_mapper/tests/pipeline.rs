//! The frame pipeline: streams assembled by stamp through drops and reordering, poses matched at
//! the frame's stamp, every bad input skipped with its reason and the map left as it was, encoder
//! output fused with the pose of the frame it came from.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use vln_core::{CameraMount, Intrinsics, Occupancy, Pose2, Stamp};
use vln_mapper::{
    ColorInput, DepthBuffer, DepthInput, FeatureImage, FrameOutcome, FramePipeline, LabelInput, MapperConfig,
    SkipReason, SyncConfig, VlMap,
};

const W: u32 = 64;
const H: u32 = 48;

fn k() -> Intrinsics {
    Intrinsics::D435_640X480.scaled_to(W, H)
}

fn config() -> MapperConfig {
    MapperConfig { feature_dim: 4, ..MapperConfig::default() }
}

fn color(t: f64) -> ColorInput {
    ColorInput { stamp: Stamp::from_secs_f64(t), width: W, height: H, rgb: vec![100; (W * H * 3) as usize] }
}

fn depth(t: f64) -> DepthInput {
    let d = common::render_floor_and_wall(&k(), &CameraMount::default(), Some(2.0));
    DepthInput { stamp: Stamp::from_secs_f64(t), width: W, height: H, depth: DepthBuffer::F32M(d) }
}

fn pipeline(want_labels: bool) -> FramePipeline {
    let sync = SyncConfig { max_queued_jobs: 8, ..SyncConfig::default() };
    let mut p = FramePipeline::new(config(), sync, want_labels).unwrap();
    p.set_intrinsics(k());
    p
}

fn integrated(out: &[FrameOutcome]) -> usize {
    out.iter().filter(|o| matches!(o, FrameOutcome::Integrated { .. })).count()
}

/// The map a single good frame at `pose` gives, built directly on the core.
fn reference_map(frames: &[(f64, Pose2)]) -> VlMap {
    let mut map = VlMap::new(config()).unwrap();
    for (t, pose) in frames {
        let d = depth(*t);
        let DepthBuffer::F32M(values) = &d.depth else { unreachable!() };
        let frame = vln_mapper::DepthFrame::with_mount(
            d.stamp,
            vln_mapper::DepthImage::F32M(values),
            k(),
            &CameraMount::default(),
            *pose,
        );
        map.integrate_depth(&frame).unwrap();
    }
    map
}

#[test]
fn reordered_streams_with_drops_give_the_same_map_as_the_core() {
    let mut p = pipeline(false);
    // Odometry at 50 Hz, moving 1 m/s along x.
    for i in 0..=60 {
        let t = 10.0 + f64::from(i) * 0.02;
        p.push_odometry(Stamp::from_secs_f64(t), Pose2::new(t - 10.0, 0.0, 0.0));
    }
    // Frames at 10.1, 10.3, 10.5, 10.7: depth before colour for some, colour of 10.3 dropped,
    // a depth of 10.9 dropped (its colour has no partner).
    p.push_depth(depth(10.3));
    p.push_color(color(10.1));
    p.push_depth(depth(10.1));
    p.push_color(color(10.5));
    p.push_color(color(10.7));
    p.push_depth(depth(10.7));
    p.push_depth(depth(10.5));
    let mut out = p.process();
    p.push_color(color(10.9));
    out.extend(p.flush());
    assert_eq!(integrated(&out), 3, "{out:?}");
    assert_eq!(p.stats().frames_used, 3);
    assert_eq!(p.stats().skipped.get(&SkipReason::UnmatchedDepth), Some(&1));
    assert_eq!(p.stats().skipped.get(&SkipReason::UnmatchedColor), Some(&1));
    let reference = reference_map(&[
        (10.1, Pose2::new(0.1, 0.0, 0.0)),
        (10.5, Pose2::new(0.5, 0.0, 0.0)),
        (10.7, Pose2::new(0.7, 0.0, 0.0)),
    ]);
    // Same cells and evidence (the order of first observation may differ: compare by cell).
    assert_eq!(p.map().observed_cells(), reference.observed_cells());
    for rec in reference.records() {
        let got = p.map().record(rec.cell).unwrap();
        assert_eq!((got.obstacle_points, got.floor_points), (rec.obstacle_points, rec.floor_points));
    }
    assert!(p.map().occupancy_grid().data.contains(&Occupancy::Obstacle));
}

#[test]
fn every_bad_input_is_skipped_with_its_reason_and_leaves_the_map_alone() {
    let mut p = FramePipeline::new(config(), SyncConfig::default(), true).unwrap();
    for i in 0..=100 {
        let t = f64::from(i) * 0.02;
        if !(1.0..1.5).contains(&t) {
            p.push_odometry(Stamp::from_secs_f64(t), Pose2::new(0.0, 0.0, 0.0));
        }
    }
    let labels = |t: f64, w: u32, h: u32| LabelInput {
        stamp: Stamp::from_secs_f64(t),
        width: w,
        height: h,
        ids: vec![3; (w * h) as usize],
    };
    let frame = |p: &mut FramePipeline, t: f64| {
        p.push_color(color(t));
        p.push_labels(labels(t, W, H));
        p.push_depth(depth(t));
    };
    // No CameraInfo yet.
    frame(&mut p, 0.1);
    let out = p.process();
    assert_eq!(
        out,
        vec![FrameOutcome::Skipped {
            stamp: Stamp::from_secs_f64(0.1),
            reason: SkipReason::MissingCameraInfo
        }]
    );
    // A CameraInfo of the wrong size: the images are refused before they wait for partners.
    p.set_intrinsics(k().scaled_to(32, 24));
    frame(&mut p, 0.2);
    assert!(p.process().is_empty());
    p.set_intrinsics(Intrinsics { fx: f64::NAN, ..k() });
    p.set_intrinsics(k());
    // An image stamped far after the newest odometry (a wall-clock stamp in sim time) is refused
    // and does not make the frames after it count as waited too long.
    p.push_color(color(1.0e9));
    // Colour of another size.
    p.push_color(ColorInput { rgb: vec![0; 32 * 24 * 3], width: 32, height: 24, ..color(0.3) });
    p.push_labels(labels(0.3, W, H));
    p.push_depth(depth(0.3));
    // Label image of another size.
    p.push_color(color(0.4));
    p.push_labels(labels(0.4, 32, 24));
    p.push_depth(depth(0.4));
    // All-zero and all-NaN depth.
    p.push_color(color(0.5));
    p.push_labels(labels(0.5, W, H));
    p.push_depth(DepthInput { depth: DepthBuffer::U16(vec![0; (W * H) as usize]), ..depth(0.5) });
    p.push_color(color(0.6));
    p.push_labels(labels(0.6, W, H));
    p.push_depth(DepthInput { depth: DepthBuffer::F32M(vec![f32::NAN; (W * H) as usize]), ..depth(0.6) });
    // A frame without its label image (ground truth wanted).
    p.push_color(color(0.7));
    p.push_depth(depth(0.7));
    // A frame inside the odometry gap.
    frame(&mut p, 1.2);
    // A NaN pose.
    p.push_odometry(Stamp::from_secs_f64(2.5), Pose2 { x_m: f64::NAN, y_m: 0.0, yaw_rad: 0.0 });
    // A bad message reported by the decoder.
    p.skip(SkipReason::BadColorImage, None, "encoding bgra16 is not supported");
    p.process();
    assert_eq!(p.map().observed_cells(), 0, "no bad frame may touch the map");
    // A good frame still works afterwards.
    frame(&mut p, 1.8);
    p.process();
    p.flush();
    let s = p.stats();
    assert_eq!(s.frames_used, 1, "{s:?}");
    let count = |r: SkipReason| s.skipped.get(&r).copied().unwrap_or(0);
    assert_eq!(count(SkipReason::MissingCameraInfo), 1);
    // The 0.2 s colour and depth (CameraInfo 32x24), the 0.3 s colour (32x24).
    assert_eq!(count(SkipReason::CameraInfoSizeMismatch), 3);
    assert_eq!(count(SkipReason::BadCameraInfo), 1);
    assert_eq!(count(SkipReason::FutureStamp), 1);
    // The 0.2 s and 0.4 s label images.
    assert_eq!(count(SkipReason::LabelSizeMismatch), 2);
    assert_eq!(count(SkipReason::InvalidDepth), 2);
    // 0.3 s (its colour refused), 0.4 s (its labels refused), 0.7 s (no labels).
    assert_eq!(count(SkipReason::UnmatchedDepth), 3);
    assert_eq!(count(SkipReason::NoPose), 1);
    assert_eq!(count(SkipReason::BadOdometry), 1);
    assert_eq!(count(SkipReason::BadColorImage), 1);
    assert!(p.map().observed_cells() > 100);
    let job = p.take_job().unwrap();
    assert_eq!(job.object_ids.as_ref().unwrap().len(), (W * H) as usize);
}

#[test]
fn features_are_fused_with_the_pose_of_their_own_frame() {
    let mut p = pipeline(false);
    for i in 0..=100 {
        let t = f64::from(i) * 0.02;
        p.push_odometry(Stamp::from_secs_f64(t), Pose2::new(t, 0.0, 0.0));
    }
    p.push_color(color(0.2));
    p.push_depth(depth(0.2));
    p.process();
    let job = p.take_job().unwrap();
    // More frames arrive (the robot moves on) before the encoder finishes.
    for t in [0.6, 1.0, 1.4] {
        p.push_color(color(t));
        p.push_depth(depth(t));
    }
    p.process();
    assert_eq!(job.odom_from_base().x_m, 0.2);
    let data = vec![0.5f32; 4 * 12 * 16];
    let feats = FeatureImage { channels: 4, height: 12, width: 16, data: &data, grid: None };
    p.fuse(&job, &feats).unwrap();
    // The cells with features are exactly those the 0.2 s frame alone gives.
    let mut alone = VlMap::new(config()).unwrap();
    let d = depth(0.2);
    let DepthBuffer::F32M(values) = &d.depth else { unreachable!() };
    let frame = vln_mapper::DepthFrame::with_mount(
        d.stamp,
        vln_mapper::DepthImage::F32M(values),
        k(),
        &CameraMount::default(),
        Pose2::new(0.2, 0.0, 0.0),
    );
    alone.fuse_features(&frame, &feats).unwrap();
    assert_eq!(p.map().feature_cells(), alone.feature_cells());
    for rec in alone.records() {
        assert_eq!(p.map().feature(rec.cell), alone.feature(rec.cell));
    }
    // A feature image with the wrong channel count is refused and counted.
    let bad = FeatureImage { channels: 3, height: 12, width: 16, data: &data[..3 * 12 * 16], grid: None };
    let before = p.map().clone();
    assert!(p.fuse(&job, &bad).is_none());
    assert_eq!(p.stats().skipped.get(&SkipReason::FeaturesRejected), Some(&1));
    assert!(*p.map() == before);
}

#[test]
fn ground_truth_labels_are_awaited_only_once_one_has_arrived() {
    let mut p = pipeline(true);
    for i in 0..=100 {
        p.push_odometry(Stamp::from_secs_f64(f64::from(i) * 0.02), Pose2::new(0.0, 0.0, 0.0));
    }
    // A recording without label images: frames are geometry only, with no encoder job.
    p.push_color(color(0.1));
    p.push_depth(depth(0.1));
    assert_eq!(integrated(&p.process()), 1);
    assert!(!p.has_labels() && p.take_job().is_none());
    // From the first label image on, a frame needs its label (and gets an encoder job).
    p.push_color(color(0.3));
    p.push_labels(LabelInput {
        stamp: Stamp::from_secs_f64(0.3),
        width: W,
        height: H,
        ids: vec![1; (W * H) as usize],
    });
    p.push_depth(depth(0.3));
    assert_eq!(integrated(&p.process()), 1);
    assert!(p.has_labels());
    assert!(p.take_job().is_some_and(|j| j.object_ids.is_some()));
    p.push_color(color(0.5));
    p.push_depth(depth(0.5));
    p.push_color(color(1.5));
    let out = p.flush();
    assert_eq!(integrated(&out), 0, "a frame without its label is not used: {out:?}");
    assert_eq!(p.stats().skipped.get(&SkipReason::UnmatchedDepth), Some(&1));
}
