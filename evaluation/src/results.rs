//! `mpf eval`'s results: `results.md`, `results.csv`, the plots and `reach.md`, from pure
//! string writers (snapshot-tested) over the rows finished so far.

use crate::plot::{line_chart, Series};
use crate::protocols::ConfigurationRow as Row;
use std::fmt::Write;
use std::path::PathBuf;

fn pct(v: f64) -> String {
    format!("{:.1}", 100.0 * v)
}

/// What the report says of the whole run, fixed before the first configuration (the command
/// line is read here, at the edge, not by the writers).
pub struct ReportHeader {
    pub out_dir: PathBuf,
    pub intro: String,
    pub command: String,
    /// Whether K is compared (the plots against K are drawn).
    pub several_ks: bool,
    pub score_every: usize,
}

/// Writes results.md, results.csv, the plots and reach.md for the rows finished so far;
/// returns the Markdown.
pub fn write_report(header: &ReportHeader, rows: &[Row], partial: bool) -> anyhow::Result<String> {
    std::fs::create_dir_all(&header.out_dir)?;
    let md = results_markdown(header, rows, partial);
    write_plots(&header.out_dir, rows, header.several_ks)?;
    let reach_rows: Vec<crate::reach_report::ReachRow> = rows
        .iter()
        .map(|r| crate::reach_report::ReachRow {
            label: format!("{} {} K={} noise {}", r.protocol, r.input.name(), r.k, r.noise),
            stem: format!("reach_{}_{}_k{}_{}", r.protocol, r.input.name(), r.k, r.noise),
            sequence_seconds: r.sequence_seconds,
            eval: &r.reach,
        })
        .collect();
    crate::reach_report::write(&header.out_dir, &reach_rows, header.score_every)?;
    std::fs::write(header.out_dir.join("results.md"), &md)?;
    std::fs::write(header.out_dir.join("results.csv"), results_csv(rows))?;
    Ok(md)
}

/// results.md: the table of every configuration and method, the training times, accuracy by
/// tenth of the approach, and the plots' links.
pub fn results_markdown(header: &ReportHeader, rows: &[Row], partial: bool) -> String {
    let mut md = String::new();
    if partial {
        let _ = writeln!(
            md,
            "> **Partial**: the run is still going (or was interrupted); {} configurations finished.\n",
            rows.len()
        );
    }
    let _ = writeln!(md, "# mpf eval\n\n{}\n", header.intro);
    let _ = writeln!(md, "Command: `mpf {}`\n", header.command);
    let _ = writeln!(md, "| protocol | input | K | noise | method | accuracy % | pre-shape % | error cm | rotation deg | stays right from (median) | test points |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    for row in rows {
        for (method, e) in [("MPFNet", &row.mpfnet), ("kNN", &row.knn)] {
            let stays = e.median_stays_right_from().map(|v| format!("{:.0} %", 100.0 * v)).unwrap_or("-".into());
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {method} | {} | {} | {:.2} | {:.1} | {stays} | {} |",
                row.protocol,
                row.input.name(),
                row.k,
                row.noise,
                pct(e.overall.accuracy()),
                pct(e.overall.preshape_accuracy()),
                e.overall.error_cm(),
                e.overall.rotation_deg(),
                e.overall.points
            );
        }
    }
    let _ = writeln!(
        md,
        "\nMPFNet training time, all objects: {}\n",
        rows.iter()
            .map(|r| format!("{} {} K={} {}: {:.0} s", r.protocol, r.input.name(), r.k, r.noise, r.train_seconds))
            .collect::<Vec<_>>()
            .join("; ")
    );
    let _ = writeln!(md, "## Accuracy by tenth of the retained approach window (MPFNet)\n");
    let _ = writeln!(
        md,
        "| protocol | input | K | noise | {} |",
        (0..10).map(|t| format!("{}-{} %", t * 10, t * 10 + 10)).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(md, "|---|---|---|---|{}", "---|".repeat(10));
    for row in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} |",
            row.protocol,
            row.input.name(),
            row.k,
            row.noise,
            row.mpfnet.by_tenth.iter().map(|m| pct(m.accuracy())).collect::<Vec<_>>().join(" | ")
        );
    }
    let _ = writeln!(md, "\n![accuracy vs progress](accuracy_vs_progress.svg)\n");
    if header.several_ks {
        let _ = writeln!(md, "![accuracy vs K](accuracy_vs_k.svg) ![error vs K](error_vs_k.svg)\n");
    }
    let _ = writeln!(md, "Along the reach, every method frame by frame (fused MPFNet, the commit rule, baselines): [reach.md](reach.md)\n");
    md
}

/// results.csv: every configuration and method, overall and by tenth of the approach.
pub fn results_csv(rows: &[Row]) -> String {
    let mut csv =
        String::from("protocol,input,k,noise,method,tenth,points,accuracy,preshape_accuracy,error_cm,rotation_deg\n");
    for row in rows {
        for (method, e) in [("MPFNet", &row.mpfnet), ("kNN", &row.knn)] {
            let tenths = e.by_tenth.iter().enumerate().map(|(t, m)| (t.to_string(), m));
            for (tenth, m) in std::iter::once(("all".to_string(), &e.overall)).chain(tenths) {
                let _ = writeln!(
                    csv,
                    "{},{},{},{},{method},{tenth},{},{:.4},{:.4},{:.3},{:.2}",
                    row.protocol,
                    row.input.name(),
                    row.k,
                    row.noise,
                    m.points,
                    m.accuracy(),
                    m.preshape_accuracy(),
                    m.error_cm(),
                    m.rotation_deg()
                );
            }
        }
    }
    csv
}

/// accuracy_vs_progress.svg, and with several K accuracy_vs_k.svg and error_vs_k.svg.
fn write_plots(out_dir: &std::path::Path, rows: &[Row], several_ks: bool) -> anyhow::Result<()> {
    let series: Vec<Series> = rows
        .iter()
        .map(|r| Series {
            label: format!("{} {} K={} {}", r.protocol, r.input.name(), r.k, r.noise),
            points: r.mpfnet.by_tenth.iter().enumerate().map(|(t, m)| (t as f64 * 10.0 + 5.0, m.accuracy())).collect(),
        })
        .collect();
    std::fs::write(
        out_dir.join("accuracy_vs_progress.svg"),
        line_chart(
            "MPFNet accuracy along the approach",
            "progress through the retained window (%)",
            "accuracy",
            &series,
            (0.0, 1.0),
            false,
        ),
    )?;
    if !several_ks {
        return Ok(());
    }
    // Per configuration: (k, accuracy) and (k, error) of MPFNet.
    type Curves = (Vec<(f64, f64)>, Vec<(f64, f64)>);
    let mut by_config: std::collections::BTreeMap<String, Curves> = Default::default();
    for r in rows {
        let entry = by_config.entry(format!("{} {} {}", r.protocol, r.input.name(), r.noise)).or_default();
        entry.0.push((r.k as f64, r.mpfnet.overall.accuracy()));
        entry.1.push((r.k as f64, r.mpfnet.overall.error_cm()));
    }
    let acc: Vec<Series> = by_config.iter().map(|(l, v)| Series { label: l.clone(), points: v.0.clone() }).collect();
    let err: Vec<Series> = by_config.iter().map(|(l, v)| Series { label: l.clone(), points: v.1.clone() }).collect();
    let max_err = err.iter().flat_map(|s| s.points.iter().map(|p| p.1)).fold(1.0, f64::max);
    std::fs::write(
        out_dir.join("accuracy_vs_k.svg"),
        line_chart("MPFNet accuracy vs K", "K (clusters per pre-shape)", "accuracy", &acc, (0.0, 1.0), true),
    )?;
    std::fs::write(
        out_dir.join("error_vs_k.svg"),
        line_chart(
            "MPFNet error distance vs K",
            "K (clusters per pre-shape)",
            "error (cm)",
            &err,
            (0.0, max_err * 1.1),
            true,
        ),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use motion_field::eval::Evaluation;
    use mpfnet::checkpoint::InputKind;

    fn header(several_ks: bool) -> ReportHeader {
        ReportHeader {
            out_dir: PathBuf::from("unused"),
            intro: "Data: `d.mcap`.".into(),
            command: "eval --data d.mcap".into(),
            several_ks,
            score_every: 4,
        }
    }

    fn row(k: usize) -> Row {
        let mut mpfnet = Evaluation::default();
        mpfnet.overall.points = 10;
        mpfnet.overall.correct = 7;
        mpfnet.overall.preshape_correct = 9;
        mpfnet.by_tenth[0].points = 2;
        mpfnet.by_tenth[0].correct = 1;
        Row {
            protocol: "trial".into(),
            input: InputKind::SevenD,
            k,
            noise: "none".into(),
            mpfnet,
            knn: Evaluation::default(),
            reach: Default::default(),
            train_seconds: 12.4,
            sequence_seconds: 0.0,
        }
    }

    #[test]
    fn the_results_table_reads_one_line_per_configuration_and_method() {
        let md = results_markdown(&header(false), &[row(100)], true);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines[0], "> **Partial**: the run is still going (or was interrupted); 1 configurations finished.");
        assert_eq!(&lines[2..7], ["# mpf eval", "", "Data: `d.mcap`.", "", "Command: `mpf eval --data d.mcap`"]);
        assert!(md.contains("| trial | 7d | 100 | none | MPFNet | 70.0 | 90.0 | 0.00 | 0.0 | - | 10 |\n"), "{md}");
        assert!(md.contains("| trial | 7d | 100 | none | kNN | 0.0 | 0.0 | 0.00 | 0.0 | - | 0 |\n"), "{md}");
        assert!(md.contains("MPFNet training time, all objects: trial 7d K=100 none: 12 s\n"), "{md}");
        assert!(md.contains("| trial | 7d | 100 | none | 50.0 | 0.0 |"), "{md}");
        assert!(!md.contains("accuracy_vs_k.svg"), "one K: no plots against K");
        assert!(
            results_markdown(&header(true), &[row(1), row(5)], false).contains("![accuracy vs K](accuracy_vs_k.svg)")
        );
    }

    #[test]
    fn the_csv_has_the_overall_line_then_ten_tenths_per_method() {
        let csv = results_csv(&[row(100)]);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 1 + 2 * 11);
        assert_eq!(lines[1], "trial,7d,100,none,MPFNet,all,10,0.7000,0.9000,0.000,0.00");
        assert_eq!(lines[2], "trial,7d,100,none,MPFNet,0,2,0.5000,0.0000,0.000,0.00");
        assert!(lines[12].starts_with("trial,7d,100,none,kNN,all,0,"));
    }
}
