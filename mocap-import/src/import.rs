//! A take's frames as mocap frames: the file's own bodies (all, or those chosen by glob) and
//! the bodies a marker set solves from its markers.

use crate::marker_set::{BodySolver, MarkerSet, SolveReport};
use crate::take::{RawFrame, TakeFormat, TakeHeader, TakeReader, UpAxis};
use crate::{open_take, ImportError};
use bus_types::{FixedName, MocapFrame, RigidBody, SampleFlags, TraceHeader, MAX_RIGID_BODIES};
use std::collections::BTreeMap;
use std::path::Path;

/// Which of the file's own bodies to keep.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum BodyChoice {
    #[default]
    All,
    /// Those whose names match one of these globs.
    Matching(Vec<String>),
    /// None: only the marker set's bodies.
    None,
}

/// What an import did, to print and to record beside the frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImportSummary {
    pub frames: u64,
    /// Frames each kept body was untracked in (the file's bodies and the solved ones).
    pub untracked: BTreeMap<String, u64>,
    /// What solving the marker set found.
    pub solved: Option<SolveReport>,
    /// The reader's notes (a file cut short, rows it could not use).
    pub notes: Vec<String>,
}

/// A take being imported, one mocap frame at a time.
pub struct Import {
    reader: Box<dyn TakeReader>,
    solver: Option<BodySolver>,
    /// The file's bodies kept, by index into the header's bodies.
    kept: Vec<usize>,
    names: Vec<String>,
    ids: Vec<u32>,
    raw: RawFrame,
    base_ns: u64,
    summary: ImportSummary,
}

impl Import {
    /// Opens `path` (its format found from the content when `format` is `None`); capture times
    /// start at `base_ns`. A marker set whose bodies have no `local_mm` is learned in a first
    /// pass over the file (streamed, as the import is).
    pub fn open(
        path: &Path,
        format: Option<TakeFormat>,
        up: Option<UpAxis>,
        markers: Option<&MarkerSet>,
        bodies: &BodyChoice,
        base_ns: u64,
    ) -> Result<Self, ImportError> {
        let file = path.display().to_string();
        let reader = open_take(path, format, up)?;
        let header = reader.header().clone();
        let kept = choose_bodies(&header, bodies, &file)?;
        let mut solver = match markers {
            Some(set) => Some(BodySolver::resolve(set, &header.markers, &file)?),
            None => None,
        };
        if solver.is_none() && kept.is_empty() {
            return Err(ImportError::file(
                &file,
                if header.bodies.is_empty() {
                    format!(
                        "the take has markers only ({} markers); give a marker set with --markers FILE (`mpf inspect {file} --propose-markers FILE` writes one)",
                        header.markers.len()
                    )
                } else {
                    format!("--bodies keeps none of the take's bodies ({})", header.bodies.join(", "))
                },
            ));
        }
        if let Some(solver) = solver.as_mut().filter(|s| !s.missing_templates().is_empty()) {
            learn_templates(solver, open_take(path, Some(header.format), Some(header.up))?, &file)?;
        }
        let mut names: Vec<String> = kept.iter().map(|&b| header.bodies[b].clone()).collect();
        let mut ids: Vec<u32> = kept.iter().map(|&b| header.body_ids[b]).collect();
        if let Some(solver) = &solver {
            for name in solver.names() {
                if names.contains(&name) {
                    return Err(ImportError::file(
                        &file,
                        format!("the marker set's body `{name}` has the name of a body the take carries; rename it"),
                    ));
                }
                ids.push(ids.iter().copied().max().unwrap_or(0) + 1);
                names.push(name);
            }
        }
        if names.len() > MAX_RIGID_BODIES {
            return Err(ImportError::file(
                &file,
                format!(
                    "{} bodies ({}); at most {MAX_RIGID_BODIES} are carried: choose the ones to keep with --bodies",
                    names.len(),
                    names.join(", ")
                ),
            ));
        }
        let raw = RawFrame::for_header(&header);
        Ok(Self { reader, solver, kept, names, ids, raw, base_ns, summary: ImportSummary::default() })
    }

    pub fn header(&self) -> &TakeHeader {
        self.reader.header()
    }

    /// The bodies of every frame, in order: the file's kept bodies, then the solved ones.
    pub fn body_names(&self) -> &[String] {
        &self.names
    }

    /// The next frame; `None` after the last.
    pub fn next_frame(&mut self) -> Result<Option<MocapFrame>, ImportError> {
        if !self.reader.next_frame(&mut self.raw)? {
            return Ok(None);
        }
        let raw = &self.raw;
        let capture_ns = self.base_ns + (raw.time_s.max(0.0) * 1e9).round() as u64;
        let mut frame = MocapFrame {
            trace: TraceHeader::new(raw.frame_number, capture_ns),
            frame_number: raw.frame_number,
            n_bodies: self.names.len() as u32,
            ..Default::default()
        };
        let solved = match self.solver.as_mut() {
            Some(solver) => solver.solve(&raw.markers),
            None => vec![],
        };
        let samples = self.kept.iter().map(|&b| raw.bodies.get(b).copied().flatten()).chain(solved);
        for (slot, sample) in samples.enumerate() {
            let mut body =
                RigidBody { id: self.ids[slot], name: FixedName::new(&self.names[slot]), ..Default::default() };
            // The readers give unit quaternions and finite lengths; this is the last guard.
            match sample.filter(|s| s.pose.to_isometry().is_ok()) {
                Some(s) => {
                    body.pose = s.pose;
                    body.mean_error_m = s.mean_error_m;
                    body.flags = SampleFlags::VALID;
                }
                None => *self.summary.untracked.entry(self.names[slot].clone()).or_insert(0) += 1,
            }
            frame.bodies[slot] = body;
        }
        self.summary.frames += 1;
        Ok(Some(frame))
    }

    /// What the import did so far (complete once [`Import::next_frame`] gave `None`).
    pub fn summary(&self) -> ImportSummary {
        let mut summary = self.summary.clone();
        summary.solved = self.solver.as_ref().map(|s| s.report.clone());
        summary.notes = self.reader.notes();
        summary
    }
}

fn choose_bodies(header: &TakeHeader, choice: &BodyChoice, file: &str) -> Result<Vec<usize>, ImportError> {
    match choice {
        BodyChoice::All => Ok((0..header.bodies.len()).collect()),
        BodyChoice::None => Ok(vec![]),
        BodyChoice::Matching(globs) => {
            let mut kept = Vec::new();
            for glob in globs {
                let pattern = wildmatch::WildMatch::new(glob);
                let matched: Vec<usize> =
                    (0..header.bodies.len()).filter(|&b| pattern.matches(&header.bodies[b])).collect();
                if matched.is_empty() {
                    return Err(ImportError::file(
                        file,
                        format!("--bodies `{glob}` matches none of the take's bodies ({})", header.bodies.join(", ")),
                    ));
                }
                kept.extend(matched.into_iter().filter(|b| !kept.contains(b)).collect::<Vec<_>>());
            }
            Ok(kept)
        }
    }
}

/// Streams `reader` until every body of `solver` has its template.
fn learn_templates(solver: &mut BodySolver, mut reader: Box<dyn TakeReader>, file: &str) -> Result<(), ImportError> {
    let mut frame = RawFrame::for_header(reader.header());
    while !solver.missing_templates().is_empty() && reader.next_frame(&mut frame)? {
        solver.learn_templates(&frame.markers);
    }
    match solver.missing_templates().as_slice() {
        [] => Ok(()),
        missing => Err(ImportError::file(
            file,
            format!(
                "no frame sees every marker of {}; give their positions as `local_mm` in the marker set",
                missing.iter().map(|b| format!("body `{b}`")).collect::<Vec<_>>().join(", ")
            ),
        )),
    }
}
