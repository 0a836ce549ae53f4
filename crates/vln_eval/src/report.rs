//! `report.html`: one self-contained page a person reads after `vln eval` (inline CSS, the images
//! referenced by relative path next to it): the paper's Tables I to III beside ours, the groups the
//! paper has no table for, every task with its outcome and thumbnails, and how success is scored.
//!
//! Groups are recognised by name: `pure_motion*` (Table I, matched to the paper's rows by the asked
//! distance), `landmark` and `landmark_*` (Table II), `complex` (Table III); any other group goes
//! to the "other groups" table.

use std::fmt::Write as _;
use std::path::Path;

use crate::output::{summarise, GroupSummary, Summary};
use crate::runner::TaskResult;
use crate::EvalError;

/// The paper's Table I: asked distance, distance travelled, metres (the error is their difference).
const PAPER_MOTION: [(f64, f64); 3] = [(0.5, 0.426), (1.0, 0.748), (2.0, 1.678)];
/// The paper's Table II: success rate, mean distance to the goal (m), tasks.
const PAPER_LANDMARK: (f64, f64, usize) = (0.95, 0.66, 20);
/// The paper's Table III: success rate, mean distance to the goal (m), mean steps.
const PAPER_COMPLEX: (f64, f64, f64) = (1.0, 0.256, 88.6);

/// The images of one task, file names relative to the report's folder; a name whose file is not
/// there is shown as missing.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TaskImages {
    /// `<stem>_trajectory.png` ([`crate::write_trajectory_png`]).
    pub trajectory: Option<String>,
    /// `<stem>_map.png` ([`crate::write_map_png`]).
    pub map: Option<String>,
}

impl TaskImages {
    /// The names `vln eval --out` gives a task's images: `<stem>_trajectory.png` and
    /// `<stem>_map.png`.
    pub fn for_stem(stem: &str) -> Self {
        Self { trajectory: Some(format!("{stem}_trajectory.png")), map: Some(format!("{stem}_map.png")) }
    }
}

/// What the report shows.
#[derive(Debug, Clone, Copy)]
pub struct ReportInput<'a> {
    /// The page's title.
    pub title: &'a str,
    /// The profile the run used (a name, shown as given).
    pub profile: &'a str,
    /// The task file.
    pub tasks_file: &'a Path,
    /// The summary of `results` ([`summarise`]).
    pub summary: &'a Summary,
    /// Every task's result, in run order.
    pub results: &'a [TaskResult],
    /// The images of `results[i]` are `images[i]` (missing when `images` is shorter).
    pub images: &'a [TaskImages],
}

/// Escapes text for HTML element content and attribute values.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn pct(rate: f64) -> String {
    format!("{:.0}%", 100.0 * rate)
}

/// SPL with 2 decimals, "–" where it is defined for no task, and over how many tasks when that is
/// not all of them.
fn spl(g: &GroupSummary) -> String {
    match g.spl {
        None => "–".to_owned(),
        Some(v) if g.spl_tasks < g.tasks => format!("{v:.2} ({} of {})", g.spl_tasks, g.tasks),
        Some(v) => format!("{v:.2}"),
    }
}

/// Metres with 3 decimals; "–" for no value (tasks that could not run have no distance).
fn metres(v: Option<f64>) -> String {
    v.filter(|v| v.is_finite()).map_or_else(|| "–".to_owned(), |v| format!("{v:.3}"))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Table {
    PureMotion,
    Landmark,
    Complex,
    Other,
}

fn table_of(group: &str) -> Table {
    if group.starts_with("pure_motion") {
        Table::PureMotion
    } else if group == "landmark" || group.starts_with("landmark_") {
        Table::Landmark
    } else if group == "complex" {
        Table::Complex
    } else {
        Table::Other
    }
}

/// Appends a table: a header row and body rows, each cell already escaped; a row whose first cell
/// starts with "paper" is marked as the paper's.
fn table(html: &mut String, caption: &str, header: &[&str], rows: &[Vec<String>]) {
    let _ = write!(html, "<table>\n<caption>{}</caption>\n<tr>", escape(caption));
    for h in header {
        let _ = write!(html, "<th>{}</th>", escape(h));
    }
    html.push_str("</tr>\n");
    for row in rows {
        let class = if row.first().is_some_and(|c| c.starts_with("paper")) { " class=\"paper\"" } else { "" };
        let _ = write!(html, "<tr{class}>");
        for cell in row {
            let _ = write!(html, "<td>{cell}</td>");
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n");
}

fn groups_of(summary: &Summary, which: Table) -> Vec<&GroupSummary> {
    summary.groups.iter().filter(|g| table_of(&g.group) == which).collect()
}

fn pure_motion_table(html: &mut String, summary: &Summary) {
    let ours = groups_of(summary, Table::PureMotion);
    let header = ["", "asked (m)", "tasks", "travelled (m)", "error (m)", "SR", "SR@0.1 m", "SPL"];
    let mut rows = Vec::new();
    let matches = |g: &GroupSummary, asked: f64| g.asked_m.is_some_and(|a| (a - asked).abs() < 1e-6);
    for (asked, travelled) in PAPER_MOTION {
        rows.push(vec![
            "paper".to_owned(),
            format!("{asked:.1}"),
            "–".into(),
            format!("{travelled:.3}"),
            format!("{:.3}", asked - travelled),
            "–".into(),
            "–".into(),
            "–".into(),
        ]);
        rows.extend(ours.iter().filter(|g| matches(g, asked)).map(|g| motion_row(g)));
    }
    let unmatched = ours.iter().filter(|g| !PAPER_MOTION.iter().any(|(a, _)| matches(g, *a)));
    rows.extend(unmatched.map(|g| motion_row(g)));
    table(html, "Table I: pure motion (travelled distance, |travelled − asked|)", &header, &rows);
}

fn motion_row(g: &GroupSummary) -> Vec<String> {
    vec![
        format!("ours: {}", escape(&g.group)),
        metres(g.asked_m),
        g.tasks.to_string(),
        metres(g.mean_travelled_m),
        metres(g.mean_motion_error_m),
        pct(g.success_rate),
        pct(g.success_rate_0_1m),
        spl(g),
    ]
}

fn landmark_table(html: &mut String, summary: &Summary, results: &[TaskResult]) {
    let (sr, dist, n) = PAPER_LANDMARK;
    let mut rows = vec![vec![
        "paper".to_owned(),
        n.to_string(),
        pct(sr),
        "–".into(),
        format!("{dist:.2}"),
        "–".into(),
        "–".into(),
        "–".into(),
        "–".into(),
    ]];
    let ours = groups_of(summary, Table::Landmark);
    rows.extend(ours.iter().map(|g| path_row(format!("ours: {}", escape(&g.group)), g)));
    if ours.len() > 1 {
        let landmark: Vec<TaskResult> =
            results.iter().filter(|r| table_of(&r.group) == Table::Landmark).cloned().collect();
        rows.push(path_row("ours: all landmark tasks".into(), &summarise(&landmark).overall));
    }
    table(html, "Table II: landmark navigation", &PATH_HEADER, &rows);
}

/// The columns of Tables II and III: the paper's, then SPL and the mean path lengths.
const PATH_HEADER: [&str; 9] = [
    "",
    "tasks",
    "SR",
    "SR@0.5 m",
    "mean distance (m)",
    "mean steps",
    "SPL",
    "mean path (m)",
    "mean shortest path (m)",
];

fn path_row(name: String, g: &GroupSummary) -> Vec<String> {
    vec![
        name,
        g.tasks.to_string(),
        pct(g.success_rate),
        pct(g.success_rate_0_5m),
        metres(Some(g.mean_dist_m)),
        format!("{:.1}", g.mean_steps),
        spl(g),
        metres(g.mean_path_length_m),
        metres(g.mean_shortest_path_m),
    ]
}

fn complex_table(html: &mut String, summary: &Summary) {
    let (sr, dist, steps) = PAPER_COMPLEX;
    let mut rows = vec![vec![
        "paper".to_owned(),
        "–".into(),
        pct(sr),
        "–".into(),
        format!("{dist:.3}"),
        format!("{steps:.1}"),
        "–".into(),
        "–".into(),
        "–".into(),
    ]];
    rows.extend(
        groups_of(summary, Table::Complex).iter().map(|g| path_row(format!("ours: {}", escape(&g.group)), g)),
    );
    table(html, "Table III: complex instruction", &PATH_HEADER, &rows);
}

fn other_table(html: &mut String, summary: &Summary) {
    let other = groups_of(summary, Table::Other);
    if other.is_empty() {
        return;
    }
    let header = [
        "group",
        "tasks",
        "SR",
        "SR@0.5 m",
        "SR@0.1 m",
        "SPL",
        "said succeeded",
        "mean distance (m)",
        "std (m)",
        "max (m)",
        "mean steps",
        "mean path (m)",
        "mean shortest path (m)",
        "errors",
    ];
    let rows: Vec<Vec<String>> = other
        .iter()
        .map(|g| {
            vec![
                escape(&g.group),
                g.tasks.to_string(),
                pct(g.success_rate),
                pct(g.success_rate_0_5m),
                pct(g.success_rate_0_1m),
                spl(g),
                pct(g.said_succeeded),
                metres(Some(g.mean_dist_m)),
                metres(Some(g.std_dist_m)),
                // a group where no task ran has no distances (its max folds to 0)
                metres(Some(g.max_dist_m).filter(|_| g.mean_dist_m.is_finite())),
                format!("{:.1}", g.mean_steps),
                metres(g.mean_path_length_m),
                metres(g.mean_shortest_path_m),
                g.errors.to_string(),
            ]
        })
        .collect();
    table(html, "Other groups (no table in the paper)", &header, &rows);
}

/// A thumbnail linking to the image, or "no image" when the file is not in `dir`.
fn thumbnail(dir: &Path, name: Option<&String>, alt: &str) -> String {
    match name {
        Some(name) if dir.join(name).is_file() => {
            let name = escape(name);
            format!("<a href=\"{name}\"><img src=\"{name}\" alt=\"{alt}\" loading=\"lazy\"></a>")
        }
        _ => "<span class=\"missing\">no image</span>".to_owned(),
    }
}

fn task_table(html: &mut String, dir: &Path, results: &[TaskResult], images: &[TaskImages]) {
    let header = [
        "task",
        "instruction",
        "outcome",
        "reason",
        "success",
        "distance (m)",
        "steps",
        "path (m)",
        "shortest path (m)",
        "SPL",
        "checkpoints",
        "trajectory",
        "map",
    ];
    let none = TaskImages::default();
    let rows: Vec<Vec<String>> = results
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let img = images.get(i).unwrap_or(&none);
            let checkpoints = if r.checkpoints.is_empty() {
                "–".to_owned()
            } else {
                let marks: String = r.checkpoints.iter().map(|&c| if c { '✓' } else { '✗' }).collect();
                format!("{}/{} {marks}", r.checkpoints.iter().filter(|&&c| c).count(), r.checkpoints.len())
            };
            vec![
                escape(&r.task),
                escape(&r.instruction),
                escape(&r.outcome),
                escape(&r.reason),
                if r.success { "<span class=\"ok\">yes</span>" } else { "<span class=\"fail\">no</span>" }
                    .to_owned(),
                metres(Some(r.dist_to_goal_m)),
                r.steps.to_string(),
                metres(r.path_length_m),
                metres(r.shortest_path_m),
                r.spl.map_or_else(|| "–".to_owned(), |v| format!("{v:.2}")),
                checkpoints,
                thumbnail(dir, img.trajectory.as_ref(), "trajectory"),
                thumbnail(dir, img.map.as_ref(), "map"),
            ]
        })
        .collect();
    table(html, "Every task (a thumbnail opens the full picture)", &header, &rows);
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1200px;color:#222;\
line-height:1.4}h1{margin-bottom:.2em}.meta{color:#555}table{border-collapse:collapse;margin:1em 0 2em}\
caption{text-align:left;font-weight:600;padding:.3em 0}th,td{border:1px solid #ccc;padding:.3em .6em;\
vertical-align:top;text-align:right}td:first-child,th:first-child{text-align:left}\
th{background:#f0f0f0}tr.paper td{background:#eef3ff;font-style:italic}.ok{color:#17802f;font-weight:600}\
.fail{color:#b3261e;font-weight:600}.missing{color:#999}img{width:160px;display:block}\
.tasks td,.tasks th{text-align:left}.tasks td:nth-child(2){min-width:16em}";

/// Writes `dir/report.html` for `input` (see the module's documentation).
pub fn write_report(dir: &Path, input: &ReportInput<'_>) -> Result<(), EvalError> {
    let mut html = String::new();
    let title = escape(input.title);
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{title}</title>\n\
         <style>{STYLE}</style>\n</head>\n<body>\n<h1>{title}</h1>\n"
    );
    let overall = &input.summary.overall;
    let _ = writeln!(
        html,
        "<p class=\"meta\">profile <b>{}</b> · task file <code>{}</code> · {} tasks · SR {} · SR@0.5 m {} · \
         SPL {} · {} could not run</p>",
        escape(input.profile),
        escape(&input.tasks_file.display().to_string()),
        overall.tasks,
        pct(overall.success_rate),
        pct(overall.success_rate_0_5m),
        spl(overall),
        overall.errors,
    );
    html.push_str(
        "<h2>How success is scored</h2>\n<p>A task succeeds only when the episode itself reports \
         <i>succeeded</i> <b>and</b> the robot's true final pose (the simulator's ground truth, not its \
         odometry) lies in the task's goal region: beside an object (within reach of its footprint and \
         beyond its edge on the named side), near an object (within reach of its footprint on any \
         side), between two objects (in the gap between their facing edges), or a disc around the point goal (pure motion: half the asked distance); a task without \
         a region uses the disc of its success radius. A multi-step task must also have been in each \
         checkpoint's region when that step of the plan finished. SR@0.5 m and SR@0.1 m count the \
         episodes that reported success and stopped within that distance of the point goal; the \
         distances are to the point goal. A task that could not run counts as a failure. The \
         regions come from the world's geometry (<code>tests/tasks/make_tasks.py</code>), never from \
         the localizer's own constants. SPL (success weighted by path length, Anderson et al. 2018, \
         as habitat-lab) is <i>S</i> · <i>l</i> / max(<i>p</i>, <i>l</i>) per task, averaged: <i>S</i> \
         the success above, <i>p</i> the length of the true trajectory, <i>l</i> the shortest path from \
         the start through each checkpoint's region in order into the goal region (the success disc \
         for a task without one) in the world's true free space (5 cm cells where the robot's disc \
         fits, 8-connected, then straightened). It is not defined for a landmark that is not in the \
         world, nor for a goal the robot cannot reach: those tasks are left out of its mean (the \
         tables say over how many tasks it is). The paper reports no SPL. The paper's rows are in \
         italics.</p>\n<h2>The paper's tables and ours</h2>\n",
    );
    pure_motion_table(&mut html, input.summary);
    landmark_table(&mut html, input.summary, input.results);
    complex_table(&mut html, input.summary);
    other_table(&mut html, input.summary);
    html.push_str("<h2>Tasks</h2>\n<div class=\"tasks\">\n");
    task_table(&mut html, dir, input.results, input.images);
    html.push_str("</div>\n</body>\n</html>\n");
    let path = dir.join("report.html");
    std::fs::write(&path, html).map_err(|source| EvalError::Io { path: path.display().to_string(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(task: &str, group: &str, dist: f64, steps: u32, success: bool) -> TaskResult {
        TaskResult::sample(task, group, dist, steps, success)
    }

    #[test]
    fn the_report_has_the_papers_tables_beside_ours_and_escapes_text() {
        let mut a = result("pure-1m-1", "pure_motion_1m", 0.1, 4, true);
        a.asked_m = Some(1.0);
        a.travelled_m = Some(0.9);
        let mut b = result("pure-1m-2", "pure_motion_1m", 0.2, 4, true);
        b.asked_m = Some(1.0);
        b.travelled_m = Some(1.2);
        let mut left = result("landmark-left-1", "landmark_left", 0.3, 14, true);
        let mut between = result("landmark-between-1", "landmark_between", 1.4, 30, false);
        between.reason = "no <script>alert(1)</script> here".into();
        let mut complex = result("complex-1", "complex", 0.25, 90, true);
        complex.checkpoints = vec![true, false];
        (complex.spl, complex.path_length_m, complex.shortest_path_m) = (Some(0.8), Some(12.0), Some(9.6));
        (left.spl, left.path_length_m, left.shortest_path_m) = (Some(0.5), Some(4.0), Some(2.0));
        let mut odd = result("odd-1", "odd", f64::NAN, 0, false);
        odd.outcome = "error".into();
        odd.instruction = "Go to the <b>box</b> & \"stop\"".into();
        let results = vec![a, b, left, between, complex, odd];
        let summary = summarise(&results);
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("pure-1m-1_trajectory.png"), b"png").unwrap();
        let images: Vec<TaskImages> = results.iter().map(|r| TaskImages::for_stem(&r.task)).collect();
        let input = ReportInput {
            title: "paper <run>",
            profile: "default",
            tasks_file: Path::new("tests/tasks/paper.yaml"),
            summary: &summary,
            results: &results,
            images: &images,
        };
        write_report(dir.path(), &input).unwrap();
        let html = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
        // Table I: the paper's row and ours (mean travelled 1.05, mean error 0.15, SR 100%, one
        // of the two within 0.1 m)
        assert!(html.contains("<td>0.748</td><td>0.252</td>"), "{html}");
        assert!(html.contains("<td>ours: pure_motion_1m</td><td>1.000</td><td>2</td><td>1.050</td><td>0.150</td><td>100%</td><td>50%</td>"), "{html}");
        assert!(
            html.contains("<td>0.426</td><td>0.074</td>") && html.contains("<td>1.678</td><td>0.322</td>")
        );
        // Table II: the paper, each relation, and all landmark tasks together
        assert!(html.contains("<td>paper</td><td>20</td><td>95%</td><td>–</td><td>0.66</td>"), "{html}");
        assert!(html.contains(
            "<td>ours: landmark_left</td><td>1</td><td>100%</td><td>100%</td><td>0.300</td><td>14.0</td>"
        ));
        assert!(html.contains("<td>ours: all landmark tasks</td><td>2</td><td>50%</td><td>50%</td><td>0.850</td><td>22.0</td>"), "{html}");
        // Table III
        assert!(html.contains("<td>100%</td><td>–</td><td>0.256</td><td>88.6</td>"), "{html}");
        assert!(html.contains(
            "<td>ours: complex</td><td>1</td><td>100%</td><td>100%</td><td>0.250</td><td>90.0</td>"
        ));
        assert!(html.contains("1/2 ✓✗"));
        // SPL and the path lengths: per group, per task, and over how many tasks when not all
        assert!(
            html.contains("<td>0.250</td><td>90.0</td><td>0.80</td><td>12.000</td><td>9.600</td>"),
            "{html}"
        );
        assert!(html.contains("<td>ours: all landmark tasks</td><td>2</td><td>50%</td><td>50%</td><td>0.850</td><td>22.0</td><td>0.50 (1 of 2)</td><td>4.000</td><td>2.000</td>"), "{html}");
        assert!(html.contains("<td>12.000</td><td>9.600</td><td>0.80</td><td>1/2 ✓✗</td>"), "{html}");
        assert!(html.contains("SPL 0.65 (2 of 6)") && html.contains("max(<i>p</i>, <i>l</i>)"), "{html}");
        // other groups, the error's missing distance
        assert!(
            html.contains("Other groups") && html.contains("<td>odd</td><td>1</td><td>0%</td>"),
            "{html}"
        );
        // escaping of the title, instructions and reasons
        assert!(html.contains("<title>paper &lt;run&gt;</title>"));
        assert!(html.contains("Go to the &lt;b&gt;box&lt;/b&gt; &amp; &quot;stop&quot;"));
        assert!(html.contains("no &lt;script&gt;alert(1)&lt;/script&gt; here") && !html.contains("<script>"));
        // a thumbnail where the image exists, "no image" where it does not
        assert!(html.contains("<a href=\"pure-1m-1_trajectory.png\"><img src=\"pure-1m-1_trajectory.png\""));
        assert!(!html.contains("src=\"pure-1m-1_map.png\"") && html.contains("no image"));
        assert!(html.contains("How success is scored"));
    }

    #[test]
    fn groups_go_to_their_tables_by_name() {
        assert_eq!(table_of("pure_motion_0.5m"), Table::PureMotion);
        assert_eq!(table_of("pure_motion"), Table::PureMotion);
        assert_eq!(table_of("landmark_between"), Table::Landmark);
        assert_eq!(table_of("landmark"), Table::Landmark);
        assert_eq!(table_of("landmarks"), Table::Other);
        assert_eq!(table_of("complex"), Table::Complex);
        assert_eq!(table_of("office"), Table::Other);
        assert_eq!(escape("a<b>&'\""), "a&lt;b&gt;&amp;&#39;&quot;");
    }
}
