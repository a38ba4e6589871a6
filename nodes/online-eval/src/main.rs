//! `mpf-online-eval`: started by the launcher; see the library for the logic.

use mpf_online_eval::{Config, OnlineEvaluation, DESCRIPTOR};
use node_kit::Next;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let _config: Config = ctx.config()?;
        let mut eval = OnlineEvaluation::default();
        eval.set_start(node_kit::start_number());
        let trials = ctx.input(&mpf_online_eval::TRIALS)?;
        let predictions = ctx.input(&mpf_online_eval::PREDICTION)?;
        ctx.run(&[&trials, &predictions], |_wake| {
            while let Some(p) = predictions.receive()? {
                // The annotation of a prediction's trial was sent before its frame.
                node_kit::drain_side_input(Some(&trials), |t| eval.on_trial(t))?;
                eval.on_prediction(&p.sample, p.recv_ns);
            }
            node_kit::drain_side_input(Some(&trials), |t| eval.on_trial(t))?;
            Ok(Next::Wait)
        })?;
        let summary = eval.summary(&ctx.spec.node_id);
        if let Some(dir) = ctx.summary_dir() {
            std::fs::create_dir_all(&dir)?;
            std::fs::write(dir.join(format!("{}.md", ctx.spec.node_id)), &summary)?;
        }
        if let Some(dir) = ctx.scores_dir() {
            std::fs::create_dir_all(&dir)?;
            std::fs::write(dir.join(format!("{}.json", ctx.spec.node_id)), serde_json::to_vec(&eval.scores())?)?;
        }
        tracing::info!("\n{summary}");
        Ok(())
    })
}
