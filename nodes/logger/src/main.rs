//! `mpf-logger`: started by the launcher; see the library for the logic.

use mpf_logger::{
    log_clock_for, next_segment, pipeline_metadata, run_metadata, Config, EarlierSegment, Logger, DESCRIPTOR,
};
use node_kit::{now_ns, Next, Waitable, Wake};
use std::time::{Duration, Instant};

fn main() -> std::process::ExitCode {
    node_kit::run_node(DESCRIPTOR.kind, |ctx| {
        let config: Config = ctx.config()?;
        let configured = config.path_for(&ctx.spec.run_id, &ctx.spec.node_id);
        let inboxes = ctx.subscribe_all()?;
        let topics: Vec<&str> = inboxes.iter().map(|i| i.topic()).collect();
        // Never overwrite: a restarted logger (or a reused file name) writes the next segment.
        let (mut path, earlier) = next_segment(&configured);
        let start = node_kit::start_number();
        let mut run_metadata = run_metadata(&ctx.spec, &topics, start);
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
        let pipeline_metadata = pipeline_metadata(&ctx.spec);
        logger.write_metadata("mpf.pipeline", pipeline_metadata.clone())?;
        logger.set_log_clock(log_clock_for(&ctx.spec));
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
        let (mut last_flush, mut segment_opened) = (Instant::now(), Instant::now());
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
                last_flush = Instant::now();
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
                    segment_opened = Instant::now();
                }
            }
            Ok(Next::WaitFor(flush_every.saturating_sub(last_flush.elapsed())))
        })?;
        if let Some(dir) = ctx.summary_dir() {
            logger.attach_summaries(&dir, now_ns())?;
        }
        let totals = logger.totals();
        if let Some(dir) = ctx.losses_dir() {
            logger.write_loss_report(&path, &dir, &ctx.spec.node_id);
        }
        let path = logger.finish()?;
        tracing::info!(file = %path.display(), received = totals.received, gaps = totals.gaps, repeats = totals.repeats, "recording complete");
        Ok(())
    })
}
