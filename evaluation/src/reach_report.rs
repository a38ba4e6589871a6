//! The along-the-reach part of `mpf eval`: every method scored frame by frame on the held-out
//! reaches (`reach.md`, `reach.csv`, plots), as the live graph would predict.

use crate::plot::{line_chart, Series};
use grasp_model::{ReachEvaluation, METHODS};
use reach::score::CommitScore;
use std::fmt::Write;
use std::path::Path;

/// One configuration's reach figures and the label of its row.
pub struct ReachRow<'a> {
    pub label: String,
    /// File-name stem of its plots.
    pub stem: String,
    pub eval: &'a ReachEvaluation,
    /// Training time of the sequence models, all objects.
    pub sequence_seconds: f64,
}

fn pct(v: f64) -> String {
    format!("{:.1}", 100.0 * v)
}

fn commit_line(md: &mut String, rule: &str, c: &CommitScore) {
    let _ = writeln!(
        md,
        "| {rule} | {} | {} | {} | {:.0} % | {:.2} |",
        c.trials,
        pct(c.committed_share()),
        pct(c.committed_accuracy()),
        100.0 * c.median_commit_at(),
        c.flips_per_trial()
    );
}

/// The Markdown of the reach section; writes reach.csv and the plots into `out_dir`.
pub fn write(out_dir: &Path, rows: &[ReachRow], score_every: usize) -> anyhow::Result<String> {
    let mut md = String::from("# Along the reach\n\n");
    md.push_str(
        "Every held-out reach replayed frame by frame, causally, from 0.6 s before the hand leaves rest to \
         contact, through the same code as the inference node (`grasp-model`): the onset detector finds the \
         reach from kinematics, MPFNet answers each frame, the fusion and the commit rule run over the reach. \
         Scored every {SCORE_EVERY} frame(s); progress is the share of the reach's duration (truth: leaving \
         rest to contact). Until the onset is recognised, `mpfnet-fused` and `sequence-fused` are the single \
         MPFNet frame's answer (what the node publishes). Baselines predict a wrist pose; their pre-shape is \
         that of the nearest class. kNN searches the training field points (no noise). `sequence` is the \
         window model (present pose and its displacement over 40, 80, 160 ms) trained on the training \
         reaches: classes, a regressed end pose (log-polar, what is still to go) and the time to contact; its \
         classes are reweighed by how near their centroids are to the regressed end pose, and its wrist pose \
         is the class centroid, the regressed end pose and the present pose weighted by their expected \
         errors (`grasp_model::end_pose`). `sequence-fused` fuses its class posteriors over the reach: what \
         the node publishes for a model with a sequence head.\n\n"
            .replace("{SCORE_EVERY}", &score_every.to_string())
            .as_str(),
    );
    let mut csv = String::from("config,method,tenth,samples,preshape_accuracy,error_cm,rotation_deg\n");
    for row in rows {
        let e = row.eval;
        let _ = writeln!(md, "## {}\n", row.label);
        let _ = writeln!(
            md,
            "{} reaches; the onset detector missed {} of them (their frames are scored with the single-frame answer). Sequence model training: {:.0} s.\n",
            e.trials, e.onset_missed, row.sequence_seconds
        );
        method_table(&mut md, &mut csv, row);
        commit_table(&mut md, e);
        tenths_table(&mut md, e);
        write_plots(out_dir, row)?;
        let s = &row.stem;
        let _ = writeln!(md, "\n![pre-shape accuracy]({s}_preshape.svg) ![wrist error cm]({s}_error_cm.svg)\n![wrist error deg]({s}_error_deg.svg) ![commit curve]({s}_commit.svg) ![reliability]({s}_reliability.svg)\n");
    }
    std::fs::write(out_dir.join("reach.md"), &md)?;
    std::fs::write(out_dir.join("reach.csv"), &csv)?;
    Ok(md)
}

/// Every method's headline figures (and their rows of reach.csv).
fn method_table(md: &mut String, csv: &mut String, row: &ReachRow) {
    let e = row.eval;
    let _ = writeln!(md, "| method | pre-shape % | pre-shape % from 50 % | error cm (all) | error cm at 50 % | error cm last tenth | deg at 50 % | deg last tenth | ECE |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for (name, m) in METHODS.iter().zip(&e.methods) {
        let all = m.overall();
        let ece = if m.reliability.count() > 0 {
            format!("{:.3}", m.reliability.expected_calibration_error())
        } else {
            "-".into()
        };
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {:.2} | {:.2} | {:.2} | {:.1} | {:.1} | {ece} |",
            pct(all.preshape_accuracy()),
            pct(m.from_tenth(5).preshape_accuracy()),
            all.error_cm(),
            m.by_tenth[5].error_cm(),
            m.by_tenth[9].error_cm(),
            m.by_tenth[5].rotation_deg(),
            m.by_tenth[9].rotation_deg(),
        );
        for (tenth, t) in m.by_tenth.iter().enumerate() {
            let _ = writeln!(
                csv,
                "{},{name},{tenth},{},{:.4},{:.3},{:.2}",
                row.stem,
                t.samples,
                t.preshape_accuracy(),
                t.error_cm(),
                t.rotation_deg()
            );
        }
    }
}

/// The commit rule as configured and across its sweep.
fn commit_table(md: &mut String, e: &ReachEvaluation) {
    let _ = writeln!(md, "\nThe commit rule (fused pre-shape), per reach: committed by contact, committed pre-shape right at contact (a reach never committed counts as wrong), median progress of the first commit (never committed = 100 %), flips after the commit.\n");
    let _ = writeln!(md, "| rule | reaches | committed % | committed right % | median commit at | flips per reach |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    commit_line(md, "configured", &e.commit);
    if e.commit_sequence.trials > 0 {
        commit_line(md, "configured, on the sequence model", &e.commit_sequence);
    }
    for (config, score) in &e.sweep {
        commit_line(md, &format!("confidence >= {}, held {} s", config.confidence, config.hold_s), score);
    }
    for (config, score) in &e.sweep_sequence {
        let rule = format!("on the sequence model, confidence >= {}, held {} s", config.confidence, config.hold_s);
        commit_line(md, &rule, score);
    }
}

/// Every method by tenth of the reach: pre-shape accuracy, wrist error, time to contact.
fn tenths_table(md: &mut String, e: &ReachEvaluation) {
    let _ = writeln!(
        md,
        "\n| method | {} |",
        (0..10).map(|t| format!("{}-{} %", t * 10, t * 10 + 10)).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(md, "|---|{}", "---|".repeat(10));
    for (name, m) in METHODS.iter().zip(&e.methods) {
        let _ = writeln!(
            md,
            "| {name} pre-shape % | {} |",
            m.by_tenth.iter().map(|t| pct(t.preshape_accuracy())).collect::<Vec<_>>().join(" | ")
        );
    }
    for (name, m) in METHODS.iter().zip(&e.methods) {
        let _ = writeln!(
            md,
            "| {name} error cm | {} |",
            m.by_tenth.iter().map(|t| format!("{:.2}", t.error_cm())).collect::<Vec<_>>().join(" | ")
        );
    }
    for (name, m) in METHODS.iter().zip(&e.methods) {
        let _ = writeln!(
            md,
            "| {name} error deg | {} |",
            m.by_tenth.iter().map(|t| format!("{:.1}", t.rotation_deg())).collect::<Vec<_>>().join(" | ")
        );
    }
    // Only the sequence head estimates the time to contact (the fused variant shares it).
    for (name, m) in METHODS.iter().zip(&e.methods).filter(|(n, _)| **n == "sequence") {
        if m.overall().time_to_contact_error_ms().is_some() {
            let cells: Vec<String> = m
                .by_tenth
                .iter()
                .map(|t| t.time_to_contact_error_ms().map(|v| format!("{v:.0}")).unwrap_or("-".into()))
                .collect();
            let _ = writeln!(md, "| {name} time-to-contact error ms | {} |", cells.join(" | "));
        }
    }
}

fn by_tenth(e: &ReachEvaluation, value: impl Fn(&reach::score::Tenth) -> f64) -> Vec<Series> {
    METHODS
        .iter()
        .zip(&e.methods)
        .map(|(name, m)| Series {
            label: name.to_string(),
            points: m.by_tenth.iter().enumerate().map(|(t, x)| (t as f64 * 10.0 + 5.0, value(x))).collect(),
        })
        .collect()
}

fn write_plots(out_dir: &Path, row: &ReachRow) -> anyhow::Result<()> {
    let e = row.eval;
    let s = &row.stem;
    let x = "progress through the reach (%)";
    let pre = by_tenth(e, |t| t.preshape_accuracy());
    std::fs::write(
        out_dir.join(format!("{s}_preshape.svg")),
        line_chart(
            &format!("Pre-shape accuracy along the reach, {}", row.label),
            x,
            "pre-shape accuracy",
            &pre,
            (0.0, 1.0),
            false,
        ),
    )?;
    let cm = by_tenth(e, |t| t.error_cm());
    let max_cm = cm.iter().flat_map(|s| s.points.iter().map(|p| p.1)).fold(1.0, f64::max);
    std::fs::write(
        out_dir.join(format!("{s}_error_cm.svg")),
        line_chart(&format!("Wrist position error, {}", row.label), x, "error (cm)", &cm, (0.0, max_cm * 1.05), false),
    )?;
    let deg = by_tenth(e, |t| t.rotation_deg());
    let max_deg = deg.iter().flat_map(|s| s.points.iter().map(|p| p.1)).fold(1.0, f64::max);
    std::fs::write(
        out_dir.join(format!("{s}_error_deg.svg")),
        line_chart(
            &format!("Wrist rotation error, {}", row.label),
            x,
            "error (deg)",
            &deg,
            (0.0, max_deg * 1.05),
            false,
        ),
    )?;
    // The commit curve: committed accuracy against the median commit time, one point per threshold.
    let mut points: Vec<(f64, f64)> =
        e.sweep.iter().map(|(_, c)| (100.0 * c.median_commit_at(), c.committed_accuracy())).collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let curve = Series { label: "fused MPFNet".into(), points };
    std::fs::write(
        out_dir.join(format!("{s}_commit.svg")),
        line_chart(
            &format!("Commit time against committed accuracy, {}", row.label),
            "median first commit (% of the reach)",
            "committed pre-shape right",
            &[curve],
            (0.0, 1.0),
            false,
        ),
    )?;
    let reliability: Vec<Series> = [("mpfnet-frame", 0usize), ("mpfnet-fused", 1), ("sequence-fused", 7)]
        .iter()
        .map(|(name, i)| Series {
            label: name.to_string(),
            points: e.methods[*i]
                .reliability
                .bins
                .iter()
                .filter(|b| b.count > 0)
                .map(|b| (100.0 * b.mean_confidence(), b.accuracy()))
                .collect(),
        })
        .chain(std::iter::once(Series { label: "calibrated".into(), points: vec![(0.0, 0.0), (100.0, 1.0)] }))
        .collect();
    std::fs::write(
        out_dir.join(format!("{s}_reliability.svg")),
        line_chart(
            &format!("Reliability of the pre-shape confidence, {}", row.label),
            "confidence (%)",
            "accuracy",
            &reliability,
            (0.0, 1.0),
            false,
        ),
    )?;
    Ok(())
}
