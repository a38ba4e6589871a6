//! `mpf-logger`: started by the launcher; see the library for the logic.

use mpf_logger::{next_segment, Config, EarlierSegment, LogClock, Logger, DESCRIPTOR};
use node_kit::{now_ns, Next, Waitable, Wake};
use std::collections::BTreeMap;
use std::time::Duration;

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        let configured = config.path_for(&ctx.spec.run_id, &ctx.spec.node_id);
        let inboxes = ctx.subscribe_all()?;
        let topics: Vec<&str> = inboxes.iter().map(|i| i.topic()).collect();
        // Never overwrite: a restarted logger (or a reused file name) writes the next segment.
        let (path, earlier) = next_segment(&configured);
        let start = node_kit::start_number();
        let mut run_metadata = BTreeMap::from([
            ("run_id".to_string(), ctx.spec.run_id.clone()),
            ("logger_node".to_string(), ctx.spec.node_id.clone()),
            ("topics".to_string(), topics.join(",")),
            ("start".to_string(), start.to_string()),
        ]);
        let previous = earlier.last().filter(|_| start > 1).cloned();
        if let Some(previous) = &previous {
            tracing::warn!(previous = %previous.display(), file = %path.display(), start, "the logger restarted; its earlier segment is kept, recording the next one");
            run_metadata.insert("previous_segment".into(), previous.display().to_string());
            run_metadata.insert("segment_reason".into(), "restart".into());
        } else if !earlier.is_empty() {
            tracing::warn!(existing = %configured.display(), file = %path.display(), "the output file exists (another recording): it is kept, recording to a new file");
            run_metadata.insert("kept_existing".into(), configured.display().to_string());
        }
        let mut logger = Logger::create(&path, config.writer_options()?, run_metadata.clone())?;
        // Every node's kind and config (seeds, sigmas, files), so each segment says how it was made.
        let pipeline_metadata: BTreeMap<String, String> = ctx
            .spec
            .pipeline
            .as_object()
            .map(|nodes| nodes.iter().map(|(id, v)| (id.clone(), v.to_string())).collect())
            .unwrap_or_default();
        logger.write_metadata("mpf.pipeline", pipeline_metadata.clone())?;
        // A source replaying at another speed than recorded stamps the recorded spacing, so
        // capture times run ahead of (or behind) the wall clock, as in lock-step, where the
        // capture clock is virtual: Foxglove plays by log time, so log on the capture clock.
        let off_pace = ctx.spec.pipeline.as_object().is_some_and(|nodes| {
            nodes.values().any(|n| n["config"]["speed"].as_f64().is_some_and(|speed| speed != 1.0))
        });
        if ctx.spec.lockstep.is_some() || off_pace {
            logger.set_log_clock(LogClock::Capture);
        }
        for inbox in &inboxes {
            logger.expect_topic(inbox.topic(), inbox.topic_type(), !ctx.spec.attached);
        }
        if let Some(previous) = &previous {
            // The counts go on from the earlier segment's; samples lost while no logger ran
            // count as gaps from its last intact one.
            let earlier = EarlierSegment::read(previous, &topics);
            tracing::info!(previous = %previous.display(), damaged = earlier.damaged, carried_gaps = earlier.total_gaps, "counts continued from the earlier segment");
            logger.continue_from(&earlier);
        }
        tracing::info!(file = %path.display(), topics = ?topics, "recording");
        let flush_every = Duration::from_millis(config.flush_interval_ms.max(10));
        let mut last_flush = std::time::Instant::now();
        let mut segment_opened = std::time::Instant::now();
        let mut path = path;
        let waitables: Vec<&dyn Waitable<_>> = inboxes.iter().map(|i| i.as_ref() as &dyn Waitable<_>).collect();
        ctx.run(&waitables, |wake| {
            for inbox in &inboxes {
                while let Some(sample) = inbox.receive_any()? {
                    logger.record(&sample)?;
                }
            }
            if wake == Wake::Shutdown {
                return Ok(Next::Stop);
            }
            if last_flush.elapsed() >= flush_every {
                logger.flush(now_ns())?;
                last_flush = std::time::Instant::now();
                if config.segment_due(segment_opened.elapsed().as_secs_f64(), logger.segment_bytes()) {
                    let (next, _) = next_segment(&configured);
                    let mut metadata = run_metadata.clone();
                    metadata.insert("previous_segment".into(), path.display().to_string());
                    metadata.insert("segment_reason".into(), "rollover".into());
                    metadata.remove("kept_existing");
                    let finished = logger.roll(&next, config.writer_options()?, metadata)?;
                    logger.write_metadata("mpf.pipeline", pipeline_metadata.clone())?;
                    tracing::info!(finished = %finished.display(), next = %next.display(), "segment complete; recording the next");
                    path = next;
                    segment_opened = std::time::Instant::now();
                }
            }
            Ok(Next::WaitFor(flush_every.saturating_sub(last_flush.elapsed())))
        })?;
        // Sinks stop before recorders: their summaries (online-eval's scores) are written by now.
        if let Some(dir) = ctx.summary_dir() {
            let mut summaries: Vec<_> =
                std::fs::read_dir(&dir).into_iter().flatten().flatten().map(|e| e.path()).collect();
            summaries.sort();
            for file in summaries.iter().filter(|p| p.extension().is_some_and(|e| e == "md")) {
                let name = format!("summaries/{}", file.file_name().unwrap_or_default().to_string_lossy());
                match std::fs::read(file) {
                    Ok(bytes) => logger.attach(&name, "text/markdown", &bytes, logger.log_time_at(now_ns()))?,
                    Err(e) => tracing::warn!("cannot attach {}: {e}", file.display()),
                }
            }
        }
        let totals = logger.totals();
        // What was lost, where `mpf run` looks at exit (a recorder that lost samples fails the run).
        if let Some(dir) = ctx.summary_dir().and_then(|d| d.parent().map(|p| p.join("losses"))) {
            let by_topic: BTreeMap<&str, u64> =
                logger.counts.iter().filter(|(_, c)| c.gaps > 0).map(|(t, c)| (t.as_str(), c.gaps)).collect();
            let report =
                serde_json::json!({ "file": path.display().to_string(), "gaps": totals.gaps, "by_topic": by_topic });
            let written = std::fs::create_dir_all(&dir)
                .and_then(|()| std::fs::write(dir.join(format!("{}.json", ctx.spec.node_id)), report.to_string()));
            if let Err(e) = written {
                tracing::warn!("cannot write the loss report into {}: {e}", dir.display());
            }
        }
        let path = logger.finish()?;
        tracing::info!(file = %path.display(), received = totals.received, gaps = totals.gaps, repeats = totals.repeats, "recording complete");
        Ok(())
    })
}
