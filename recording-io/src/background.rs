//! A [`RecordingWriter`] on its own thread, for bulk writes of mocap frames.
//!
//! An import spends about half its time parsing the take and solving bodies, and half encoding
//! and compressing the recording; on two cores the two halves overlap. Frames go over in batches
//! through a bounded channel, so memory stays flat whatever the take's length, and the file is
//! the same, byte for byte, as the one a [`RecordingWriter`] writes on the caller's thread.

use crate::{RecordingWriter, WriteError};
use bus_types::MocapFrame;
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

/// Frames per batch sent to the writer thread.
const BATCH: usize = 512;
/// Batches in flight: how far the reader may run ahead of the writer.
const IN_FLIGHT: usize = 4;

/// Writes mocap frames on one channel from a thread of its own; [`Self::finish`] gives the
/// writer back for metadata and its own `finish`.
pub struct BackgroundFrameWriter {
    batch: Vec<MocapFrame>,
    sender: Option<SyncSender<Vec<MocapFrame>>>,
    thread: Option<JoinHandle<Result<RecordingWriter, WriteError>>>,
}

impl BackgroundFrameWriter {
    /// Starts the writer thread: each frame is written on `bus_topic`, logged at its capture time.
    pub fn spawn(mut writer: RecordingWriter, bus_topic: &str) -> Self {
        let (sender, receiver) = sync_channel::<Vec<MocapFrame>>(IN_FLIGHT);
        let topic = bus_topic.to_string();
        let thread = std::thread::Builder::new()
            .name("recording-writer".into())
            .spawn(move || {
                for batch in receiver {
                    for frame in &batch {
                        writer.write_frame(&topic, frame, frame.trace.capture_ns)?;
                    }
                }
                Ok(writer)
            })
            .expect("the OS refused a thread for the recording writer");
        Self { batch: Vec::with_capacity(BATCH), sender: Some(sender), thread: Some(thread) }
    }

    /// Queues one frame. An error is the writer's own (the file could not be written); the frames
    /// after it are not written.
    pub fn write(&mut self, frame: MocapFrame) -> Result<(), WriteError> {
        self.batch.push(frame);
        if self.batch.len() >= BATCH {
            self.send()?;
        }
        Ok(())
    }

    fn send(&mut self) -> Result<(), WriteError> {
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        let sent = self.sender.as_ref().is_some_and(|s| s.send(batch).is_ok());
        if sent {
            return Ok(());
        }
        // The thread stopped early, which it does only on an error: that error is the answer.
        match self.join() {
            Err(e) => Err(e),
            Ok(_) => unreachable!("the writer thread ends on its own only with an error"),
        }
    }

    fn join(&mut self) -> Result<RecordingWriter, WriteError> {
        self.sender = None;
        let thread = self.thread.take().expect("joined once");
        thread.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    }

    /// Writes what is queued and waits for the thread: the writer, with every frame written.
    pub fn finish(mut self) -> Result<RecordingWriter, WriteError> {
        if !self.batch.is_empty() {
            self.send()?;
        }
        self.join()
    }
}

impl Drop for BackgroundFrameWriter {
    fn drop(&mut self) {
        // Dropped without `finish` (the caller's read failed): stop the thread and drop its
        // writer; the caller removes the file.
        if self.thread.is_some() {
            let _ = self.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WriterOptions;
    use bus_types::Pose;

    fn frames(n: usize) -> Vec<MocapFrame> {
        (0..n)
            .map(|i| {
                let pose = Pose { translation: [i as f64 * 1e-3, 0.1, 0.2], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] };
                let mut frame = MocapFrame::of_bodies(i as u64, 1_000 + i as u64 * 4_166_667, &[(1, "hand", pose)]);
                frame.frame_number = i as u64;
                frame
            })
            .collect()
    }

    #[test]
    fn writes_the_same_file_as_the_writer_on_the_callers_thread() {
        let dir = std::env::temp_dir().join(format!("mpf-background-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let options = WriterOptions { foxglove_views: false, ..Default::default() };
        let frames = frames(3 * BATCH + 17);
        let direct = dir.join("direct.mcap");
        let mut writer = RecordingWriter::create(&direct, options.clone()).unwrap();
        for frame in &frames {
            writer.write_frame("rig.mocap", frame, frame.trace.capture_ns).unwrap();
        }
        writer.finish().unwrap();
        let threaded = dir.join("threaded.mcap");
        let mut background =
            BackgroundFrameWriter::spawn(RecordingWriter::create(&threaded, options).unwrap(), "rig.mocap");
        for frame in frames {
            background.write(frame).unwrap();
        }
        background.finish().unwrap().finish().unwrap();
        let (direct, threaded) = (std::fs::read(&direct).unwrap(), std::fs::read(&threaded).unwrap());
        let _ = std::fs::remove_dir_all(&dir);
        assert!(direct.len() > 10_000);
        assert_eq!(direct, threaded);
    }
}
