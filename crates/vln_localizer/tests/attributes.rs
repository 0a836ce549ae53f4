//! Landmarks told apart by an attribute ("the red chair" beside a green one) on a map whose cells
//! read like LSeg's: each cell's scores a few hundredths apart between the colour variants of a
//! noun, with per-cell noise larger than the gap, so that a cell's best label is often the wrong
//! variant while the mean over an object's cells is right. Ours (`evidence`) against the paper's
//! grounding (`paper`) on the same map.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use vln_core::{Cell, LabelGrid, LabelScore, Pose2, QueryAnswer};
use vln_localizer::{
    ChoiceReason, Grounding, GroundingMode, Localizer, LocalizerConfig, LocalizerError, MapQuery,
};
use vln_parser::MacroAction;

/// An object of the scene: a square of cells whose features read as `colour noun`.
struct Object {
    colour: &'static str,
    noun: &'static str,
    centre: [f64; 2],
    half_m: f64,
}

/// A map query over a scene: every cell's score for any label list, computed as a stand-in for
/// LSeg features would give it (the same numbers whichever labels are asked).
struct Scene {
    objects: Vec<Object>,
    /// Half-width of the per-cell, per-label noise.
    noise: f32,
    /// A word asked for that names a mapped label under another name, the label, and their text
    /// cosine: the word scores a little below the label on its cells, as CLIP puts a synonym
    /// close to but not onto the label LSeg was trained with.
    synonym: Option<(&'static str, &'static str, f32)>,
}

/// Deterministic noise in [-1, 1] per cell and label text.
fn jitter(cell: Cell, label: &str) -> f32 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in label.bytes().chain(cell.col.to_le_bytes()).chain(cell.row.to_le_bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h ^= h >> 29;
    ((h % 20_001) as f32 / 10_000.0) - 1.0
}

impl Scene {
    fn score(&self, cell: Cell, p: [f64; 2], label: &str) -> f32 {
        if let Some((word, mapped, _)) = self.synonym {
            if label == word {
                return self.score(cell, p, mapped) - 0.004;
            }
        }
        let object = self
            .objects
            .iter()
            .find(|o| (p[0] - o.centre[0]).abs() < o.half_m && (p[1] - o.centre[1]).abs() < o.half_m);
        let base = match object {
            // The object's own phrase best, its noun next, the noun with another colour close
            // behind (colour is weak in LSeg's features), anything else far below.
            Some(o) if label == format!("{} {}", o.colour, o.noun) => 0.930,
            Some(o) if label == o.noun => 0.927,
            Some(o) if label.ends_with(&format!(" {}", o.noun)) => 0.924,
            Some(_) => 0.60,
            None if label == "floor" => 0.90,
            None => 0.50,
        };
        base + self.noise * jitter(cell, label)
    }
}

impl MapQuery for Scene {
    fn query(&mut self, labels: &[String], scored: usize) -> Result<QueryAnswer, LocalizerError> {
        let f = common::frame();
        // A 6 m x 6 m window from (-1, -3) to (5, 3).
        let (a, b) = (f.cell_of([-1.0, -3.0]), f.cell_of([5.0, 3.0]));
        let origin = Cell { col: a.col.min(b.col), row: a.row.min(b.row) };
        let mut best = LabelGrid::filled(f, origin, 120, 120, None);
        let cells = best.data.len();
        let mut scores = vec![f32::NAN; scored * cells];
        for i in 0..cells {
            let cell = best.cell_at(i);
            let p = f.cell_centre_in_odom(cell);
            let row: Vec<f32> = labels.iter().map(|l| self.score(cell, p, l)).collect();
            let (label, score) =
                row.iter()
                    .enumerate()
                    .fold((0, f32::NEG_INFINITY), |b, (j, &s)| if s > b.1 { (j, s) } else { b });
            best.data[i] = Some(LabelScore { label: label as u16, score });
            for (l, &s) in row.iter().enumerate().take(scored) {
                scores[l * cells + i] = s;
            }
        }
        Ok(QueryAnswer { best, scored, scores })
    }

    fn text_cosines(&mut self, phrase: &str, labels: &[String]) -> Result<Option<Vec<f32>>, LocalizerError> {
        Ok(self.synonym.map(|(word, mapped, cosine)| {
            labels.iter().map(|l| if phrase == word && l == mapped { cosine } else { 0.8 }).collect()
        }))
    }
}

/// A green chair 2 m ahead and a red one 3.5 m ahead (both in front of the robot at the origin
/// facing +x), 0.5 m each.
fn two_chairs() -> Scene {
    Scene {
        objects: vec![
            Object { colour: "green", noun: "chair", centre: [2.0, 0.5], half_m: 0.25 },
            Object { colour: "red", noun: "chair", centre: [3.5, -0.5], half_m: 0.25 },
        ],
        noise: 0.01,
        synonym: None,
    }
}

fn localizer(mode: GroundingMode) -> Localizer {
    Localizer::new(LocalizerConfig { grounding: mode, ..LocalizerConfig::default() }).unwrap()
}

fn go_to(landmark: &str) -> MacroAction {
    MacroAction::MoveTo { landmark: landmark.into(), near: None }
}

/// The chosen cluster's centre, or the reasons it was not found.
fn ground(mode: GroundingMode, landmark: &str) -> Result<[f64; 2], (Vec<String>, Vec<String>)> {
    let mut scene = two_chairs();
    match localizer(mode).ground(&go_to(landmark), Pose2::default(), None, &[], &mut scene).unwrap() {
        Grounding::Goal { landmarks, .. } => Ok(landmarks[0].chosen_cluster().unwrap().centre_in_odom),
        Grounding::NotFound { missing, why } => Err((missing, why)),
    }
}

fn near(a: [f64; 2], b: [f64; 2]) -> bool {
    (a[0] - b[0]).hypot(a[1] - b[1]) < 0.2
}

#[test]
fn cells_alone_do_not_tell_the_chairs_apart() {
    // The premise: asked as the paper asks (the landmark, the defaults, no other colour), a good
    // share of the green chair's cells are won by "red chair".
    let mut scene = two_chairs();
    let labels: Vec<String> = ["red chair", "chair", "floor"].map(String::from).to_vec();
    let answer = scene.query(&labels, 0).unwrap();
    let f = answer.best.frame;
    let on_green: Vec<_> = answer
        .best
        .iter()
        .filter(|(c, _)| {
            let p = f.cell_centre_in_odom(*c);
            (p[0] - 2.0).abs() < 0.25 && (p[1] - 0.5).abs() < 0.25
        })
        .collect();
    let won_by_red = on_green.iter().filter(|(_, v)| v.unwrap().label == 0).count();
    assert!(won_by_red * 4 >= on_green.len(), "{won_by_red} of {} cells", on_green.len());
}

#[test]
fn the_red_chair_is_the_red_one_for_ours_and_the_nearer_chair_for_the_papers() {
    let red = [3.5, -0.5];
    let green = [2.0, 0.5];
    let ours = ground(GroundingMode::Evidence, "red chair").unwrap();
    assert!(near(ours, red), "ours chose {ours:?}");
    let ours = ground(GroundingMode::Evidence, "green chair").unwrap();
    assert!(near(ours, green), "ours chose {ours:?}");
    // The paper's: the cells won by "red chair" on the green chair form a cluster too, and it is
    // the nearest in front.
    let paper = ground(GroundingMode::Paper, "red chair").unwrap();
    assert!(near(paper, green), "the paper's grounding chose {paper:?}");
}

#[test]
fn an_absent_attribute_is_refused_with_what_was_seen() {
    let (missing, why) = ground(GroundingMode::Evidence, "blue chair").unwrap_err();
    assert_eq!(missing, ["blue chair"]);
    let why = why.join("; ");
    assert!(
        why.contains("2 object(s)") && why.contains("'green chair'") && why.contains("'red chair'"),
        "{why}"
    );
    // "Where is the blue chair?" says the same.
    let (found, why) = localizer(GroundingMode::Evidence)
        .where_is_explained("blue chair", Pose2::default(), &mut two_chairs())
        .unwrap();
    assert!(found.is_empty() && why.unwrap().contains("'red chair'"));
    // The paper's goes to a chair anyway (no cell is won by "blue chair" only through noise, or
    // some are: either way it never says why).
    if let Err((_, why)) = ground(GroundingMode::Paper, "blue chair") {
        assert!(why.is_empty());
    }
}

#[test]
fn a_synonym_of_a_default_label_finds_its_object_only_when_taken_for_it() {
    // A sofa 2 m ahead; asked for as "the couch", which scores just below "sofa" on its cells.
    let scene = |cosine| Scene {
        objects: vec![Object { colour: "grey", noun: "sofa", centre: [2.0, 0.0], half_m: 0.4 }],
        noise: 0.001,
        synonym: Some(("couch", "sofa", cosine)),
    };
    let ground_in = |mode, cosine| {
        localizer(mode).ground(&go_to("couch"), Pose2::default(), None, &[], &mut scene(cosine)).unwrap()
    };
    match ground_in(GroundingMode::Evidence, 0.995) {
        Grounding::Goal { landmarks, .. } => {
            assert!(near(landmarks[0].chosen_cluster().unwrap().centre_in_odom, [2.0, 0.0]));
        }
        other => panic!("ours did not find the couch: {other:?}"),
    }
    // The paper's grounding: "sofa" wins every cell, so no couch is on the map; the same for ours
    // when the text space does not put the two words together (below `synonym_min_cosine`).
    for (mode, cosine) in [(GroundingMode::Paper, 0.995), (GroundingMode::Evidence, 0.95)] {
        assert!(matches!(ground_in(mode, cosine), Grounding::NotFound { .. }), "{mode:?} at {cosine}");
    }
}

#[test]
fn a_landmark_without_an_attribute_is_grounded_as_the_paper_does() {
    for mode in [GroundingMode::Evidence, GroundingMode::Paper] {
        let chosen = ground(mode, "chair").unwrap();
        assert!(near(chosen, [2.0, 0.5]), "{mode:?}: {chosen:?}");
    }
}

#[test]
fn a_cluster_followed_since_the_step_began_is_dropped_once_it_reads_as_another_attribute() {
    // The step began on the green chair's cluster (as if the early frames read it as red); now it
    // reads as green, so it is no longer a red chair: the red one is chosen.
    let loc = localizer(GroundingMode::Evidence);
    let mut scene = two_chairs();
    let tracked = [Some([2.0, 0.5])];
    match loc.ground(&go_to("red chair"), Pose2::default(), None, &tracked, &mut scene).unwrap() {
        Grounding::Goal { landmarks, .. } => {
            let fix = &landmarks[0];
            assert!(near(fix.chosen_cluster().unwrap().centre_in_odom, [3.5, -0.5]));
            assert_ne!(fix.reason, ChoiceReason::Tracked);
            let reading = fix.chosen_cluster().unwrap().attribute.clone().unwrap();
            assert_eq!(reading.best, "red chair");
            assert!(reading.margin > 0.0);
        }
        other => panic!("{other:?}"),
    }
}
