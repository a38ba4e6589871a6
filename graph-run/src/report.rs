//! The online evaluation's report: every figure offline beside online, whether they agree,
//! by tenth of the reach, and its plot.

use evaluation::plot::{line_chart, Series};
use mpf_online_eval::OnlineScores;
use reach::score::{CommitScore, MethodScore};
use std::fmt::Write;
use std::path::Path;
use std::time::Duration;

/// Every figure compared, offline and online, for one method of answering.
struct Compared<'a> {
    name: &'a str,
    offline: &'a MethodScore,
    online: &'a MethodScore,
}

/// One row of the comparison: a figure, its two values and whether it is a percentage (the
/// agreement is judged on percentages, in points).
struct Line {
    figure: String,
    offline: f64,
    online: f64,
    percent: bool,
}

fn method_lines(c: &Compared) -> Vec<Line> {
    let (off, on) = (c.offline.overall(), c.online.overall());
    let (off50, on50) = (c.offline.from_tenth(5), c.online.from_tenth(5));
    vec![
        Line {
            figure: format!("{} pre-shape % (whole reach)", c.name),
            offline: 100.0 * off.preshape_accuracy(),
            online: 100.0 * on.preshape_accuracy(),
            percent: true,
        },
        Line {
            figure: format!("{} pre-shape % from 50 %", c.name),
            offline: 100.0 * off50.preshape_accuracy(),
            online: 100.0 * on50.preshape_accuracy(),
            percent: true,
        },
        Line {
            figure: format!("{} wrist error cm", c.name),
            offline: off.error_cm(),
            online: on.error_cm(),
            percent: false,
        },
        Line {
            figure: format!("{} wrist error deg", c.name),
            offline: off.rotation_deg(),
            online: on.rotation_deg(),
            percent: false,
        },
        Line {
            figure: format!("{} samples scored", c.name),
            offline: off.samples as f64,
            online: on.samples as f64,
            percent: false,
        },
    ]
}

fn commit_lines(offline: &CommitScore, online: &CommitScore) -> Vec<Line> {
    vec![
        Line {
            figure: "reaches committed %".into(),
            offline: 100.0 * offline.committed_share(),
            online: 100.0 * online.committed_share(),
            percent: true,
        },
        Line {
            figure: "committed pre-shape right %".into(),
            offline: 100.0 * offline.committed_accuracy(),
            online: 100.0 * online.committed_accuracy(),
            percent: true,
        },
        Line {
            figure: "median first commit, % of the reach".into(),
            offline: 100.0 * offline.median_commit_at(),
            online: 100.0 * online.median_commit_at(),
            percent: true,
        },
        Line {
            figure: "flips per reach".into(),
            offline: offline.flips_per_trial(),
            online: online.flips_per_trial(),
            percent: false,
        },
        Line { figure: "reaches".into(), offline: offline.trials as f64, online: online.trials as f64, percent: false },
    ]
}

/// The largest difference in points over the percentage lines, and its figure.
fn largest_difference(lines: &[Line]) -> (f64, &str) {
    lines
        .iter()
        .filter(|l| l.percent)
        .map(|l| ((l.online - l.offline).abs(), l.figure.as_str()))
        .fold((0.0, "-"), |best, next| if next.0 > best.0 || next.0.is_nan() { next } else { best })
}

/// What the graph run gave, beside the offline score, as Markdown.
pub struct OnlineReport<'a> {
    pub command: String,
    pub session: &'a Path,
    pub session_hash: &'a str,
    pub pipeline: &'a Path,
    pub model: &'a Path,
    pub sequence_head: bool,
    pub run_id: &'a str,
    pub wall: Duration,
    pub frames: u64,
    pub online: &'a OnlineScores,
    pub offline: &'a grasp_model::ReachEvaluation,
}

impl OnlineReport<'_> {
    /// The Markdown and whether every percentage agrees within [`AGREEMENT_POINTS`].
    pub fn markdown(&self) -> (String, bool) {
        let (fused_index, fused_name) = if self.sequence_head { (7, "sequence-fused") } else { (1, "mpfnet-fused") };
        let offline_commit = if self.sequence_head { &self.offline.commit_sequence } else { &self.offline.commit };
        let mut lines = method_lines(&Compared {
            name: "mpfnet-frame",
            offline: &self.offline.methods[0],
            online: &self.online.frame,
        });
        lines.extend(method_lines(&Compared {
            name: fused_name,
            offline: &self.offline.methods[fused_index],
            online: &self.online.fused,
        }));
        lines.extend(commit_lines(offline_commit, &self.online.commit));
        let (worst, worst_figure) = largest_difference(&lines);
        let agree = worst <= AGREEMENT_POINTS;

        let mut md = String::from("# mpf eval --online\n\n");
        let _ = writeln!(md, "Command: `mpf {}`\n", self.command);
        let _ = writeln!(
            md,
            "Session `{}` ({}) replayed through `{}` as fast as the graph goes (speed 0, backpressured: no sample overwritten), model `{}`{}. \
             Offline: the same model on the same reaches (`mpf eval --model`, every frame scored), by the same scoring code.\n",
            self.session.display(),
            self.session_hash,
            self.pipeline.display(),
            self.model.display(),
            if self.sequence_head { " (with a sequence head: the reach answer is `sequence-fused`)" } else { "" }
        );
        md.push_str(&self.graph_paragraph());
        let _ = writeln!(md, "| figure | offline | online (graph) | online - offline |");
        let _ = writeln!(md, "|---|---|---|---|");
        for l in &lines {
            let (digits, unit) = if l.percent { (1, " points") } else { (2, "") };
            let _ = writeln!(
                md,
                "| {} | {:.digits$} | {:.digits$} | {:+.digits$}{unit} |",
                l.figure,
                l.offline,
                l.online,
                l.online - l.offline
            );
        }
        let _ = writeln!(
            md,
            "\n{}: the largest difference is {:.1} points ({worst_figure}); agreement means every percentage within {AGREEMENT_POINTS} points.\n",
            if agree { "Online and offline agree" } else { "**Online and offline disagree**" },
            worst
        );
        md.push_str(&self.tenths_table(fused_index, fused_name));
        let _ = writeln!(md, "\n![pre-shape accuracy along the reach, online and offline]({PLOT_FILE})\n");
        let _ = writeln!(md, "Every offline method along the same reaches: [reach.md](reach.md)");
        (md, agree)
    }

    /// What the graph run did: frames, predictions, trials, latency, a restart.
    fn graph_paragraph(&self) -> String {
        let seconds = self.wall.as_secs_f64();
        let o = self.online;
        format!(
            "Graph run `{}`: {} frames replayed in {:.1} s ({:.0} frames/s); {} predictions received, {} frames without one; {} trials announced; {} predictions during reaches, {} outside them, {} not valid; end to end p50 {:.0} us, p99 {:.0} us{}.\n\n",
            self.run_id,
            self.frames,
            seconds,
            self.frames as f64 / seconds.max(1e-9),
            o.predictions,
            self.frames.saturating_sub(o.predictions),
            o.trials,
            o.scored,
            o.outside_reach,
            o.invalid,
            o.latency_p50_us,
            o.latency_p99_us,
            if o.start > 1 { format!("; **the evaluation node restarted** (start {}): it missed what came before", o.start) } else { String::new() }
        )
    }

    /// Pre-shape accuracy by tenth of the reach, offline and online, per method.
    fn tenths_table(&self, fused_index: usize, fused_name: &str) -> String {
        let mut md = String::new();
        let _ = writeln!(
            md,
            "| pre-shape % by tenth of the reach | {} |",
            (0..10).map(|t| format!("{}-{} %", t * 10, t * 10 + 10)).collect::<Vec<_>>().join(" | ")
        );
        let _ = writeln!(md, "|---|{}", "---|".repeat(10));
        let rows = [
            ("mpfnet-frame offline", &self.offline.methods[0]),
            ("mpfnet-frame online", &self.online.frame),
            (&format!("{fused_name} offline") as &str, &self.offline.methods[fused_index]),
            (&format!("{fused_name} online"), &self.online.fused),
        ];
        for (label, m) in rows {
            let cells: Vec<String> =
                m.by_tenth.iter().map(|t| format!("{:.1}", 100.0 * t.preshape_accuracy())).collect();
            let _ = writeln!(md, "| {label} | {} |", cells.join(" | "));
        }
        md
    }

    /// Pre-shape accuracy by tenth of the reach, online beside offline, as an SVG.
    pub fn plot(&self) -> String {
        let (fused_index, fused_name) = if self.sequence_head { (7, "sequence-fused") } else { (1, "mpfnet-fused") };
        let curve = |label: String, m: &MethodScore| Series {
            label,
            points: m
                .by_tenth
                .iter()
                .enumerate()
                .map(|(t, x)| (t as f64 * 10.0 + 5.0, x.preshape_accuracy()))
                .collect(),
        };
        let series = [
            curve("mpfnet-frame offline".into(), &self.offline.methods[0]),
            curve("mpfnet-frame online".into(), &self.online.frame),
            curve(format!("{fused_name} offline"), &self.offline.methods[fused_index]),
            curve(format!("{fused_name} online"), &self.online.fused),
        ];
        line_chart(
            "Pre-shape accuracy along the reach: the graph (online) and offline",
            "progress through the reach (%)",
            "pre-shape accuracy",
            &series,
            (0.0, 1.0),
            false,
        )
    }
}

/// The plot `online.md` shows.
pub const PLOT_FILE: &str = "online_vs_offline.svg";

/// How far apart (percentage points) the online and offline figures may be and still agree.
pub const AGREEMENT_POINTS: f64 = 2.0;
