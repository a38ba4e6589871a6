//! `mpf._mpf`: the inference node's own code, called from Python.
//!
//! `Model.predict` and `ReachPredictor.push` run `mpf_mpfnet_infer::GraspPredictor`, the very
//! type the `mpfnet-infer` node runs on every sample, so a notebook gets what the node would
//! have published for the same inputs. Nothing here re-implements the model: it converts arrays
//! to hand samples and predictions to arrays. Bad input raises a Python exception naming the
//! file, the field or the row; it never crashes the interpreter.

use bus_types::layout::{FieldKind, Scalar};
use bus_types::{GraspCandidate, GraspPrediction, HandInObject, Pose, ReachFlags, SampleFlags, TopicType, TraceHeader};
use grasp_model::ReachConfig;
use mpf_mpfnet_infer::GraspPredictor;
use mpfnet::checkpoint::ModelFile;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray2};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A trained model file (`mpf train` writes one): one network per object, with its classes.
#[pyclass(module = "mpf", frozen)]
struct Model {
    file: ModelFile,
    path: String,
    /// The node's predictor, kept for `predict`: a frame's answer does not depend on the
    /// reach state it carries, and building one copies every network of the file.
    frames: std::sync::Mutex<GraspPredictor>,
}

#[pymethods]
impl Model {
    /// Loads a model file; raises OSError (unreadable) or ValueError (not an mpf model, or one
    /// this build cannot use), with the file named.
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        let shown = path.display().to_string();
        let file = ModelFile::load(&path).map_err(|e| match e {
            mpfnet::checkpoint::CheckpointError::Io { .. } => PyOSError::new_err(e.to_string()),
            other => PyValueError::new_err(other.to_string()),
        })?;
        let frames = GraspPredictor::new(file.clone(), ReachConfig::default())
            .map_err(|e| PyValueError::new_err(format!("{shown}: {e}")))?;
        Ok(Self { file, path: shown, frames: std::sync::Mutex::new(frames) })
    }

    /// The pre-shape names, in the order pre-shape indices refer to.
    #[getter]
    fn preshapes(&self) -> Vec<String> {
        self.file.preshapes.clone()
    }

    /// `(object_id, object_name)` of every object the model has a network for.
    #[getter]
    fn objects(&self) -> Vec<(u32, String)> {
        self.file.objects.iter().map(|o| (o.object_id, o.object_name.clone())).collect()
    }

    /// The input encoding the model was trained on (`7d`: position and quaternion).
    #[getter]
    fn input(&self) -> &'static str {
        self.file.input.name()
    }

    fn __repr__(&self) -> String {
        format!("Model({:?}: {} objects, pre-shapes {:?})", self.path, self.file.objects.len(), self.file.preshapes)
    }

    /// Every row of `poses` (N x 7: x, y, z in metres and qx, qy, qz, qw, the hand in the
    /// object's frame) through the model's network for `object_id`, as the inference node
    /// answers each frame. Returns a dict of arrays: `valid` (N,), `preshape`, `cls`,
    /// `probability` (N,), `wrist` (N, 7), and the runner-ups `runner_up_preshape`,
    /// `runner_up_cls`, `runner_up_probability` (N, 2) and `runner_up_wrist` (N, 2, 7).
    /// A row that is not a finite pose with a unit quaternion gives `valid = False`.
    #[pyo3(signature = (poses, object_id))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        poses: PyReadonlyArray2<'py, f64>,
        object_id: u32,
    ) -> PyResult<Bound<'py, PyDict>> {
        let poses = poses.as_array();
        if poses.ncols() != 7 {
            return Err(PyValueError::new_err(format!(
                "poses: {} columns; give N x 7 (x, y, z, qx, qy, qz, qw)",
                poses.ncols()
            )));
        }
        self.check_object(object_id)?;
        let rows: Vec<[f64; 7]> =
            poses.rows().into_iter().map(|r| [r[0], r[1], r[2], r[3], r[4], r[5], r[6]]).collect();
        // Frames at 240 Hz from 0: a frame's own answer does not depend on the time or on what
        // earlier calls left in the reach state (time going back starts a new stream anyway).
        // Through the networks in queues, as the node catches up: the same bytes as one by one.
        let predictions: Vec<GraspPrediction> = py.detach(|| {
            let mut predictor = self.frames.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
            let hands: Vec<_> = rows
                .iter()
                .enumerate()
                .map(|(i, row)| hand_sample(i as u64, i as u64 * 4_166_667, row, object_id))
                .collect();
            let mut predictions = Vec::with_capacity(hands.len());
            for queue in hands.chunks(mpf_mpfnet_infer::MAX_QUEUED) {
                predictor.predict_queued(queue, &mut predictions);
            }
            predictions
        });
        frame_arrays(py, &predictions)
    }
}

impl Model {
    fn check_object(&self, object_id: u32) -> PyResult<()> {
        if self.file.objects.iter().any(|o| o.object_id == object_id) {
            return Ok(());
        }
        let known: Vec<String> =
            self.file.objects.iter().map(|o| format!("{} ({})", o.object_id, o.object_name)).collect();
        Err(PyValueError::new_err(format!(
            "{}: no network for object {object_id}; it has {}",
            self.path,
            known.join(", ")
        )))
    }

    fn predictor(&self, reach: ReachConfig) -> PyResult<GraspPredictor> {
        GraspPredictor::new(self.file.clone(), reach).map_err(|e| PyValueError::new_err(format!("{}: {e}", self.path)))
    }
}

/// A hand sample as the frame transformer publishes it: VALID when the pose is a finite pose
/// with a unit quaternion (else REJECTED_INPUT, which the predictor answers without VALID).
fn hand_sample(sequence: u64, capture_ns: u64, row: &[f64; 7], object_id: u32) -> HandInObject {
    let pose = Pose { translation: [row[0], row[1], row[2]], rotation_xyzw: [row[3], row[4], row[5], row[6]] };
    let flags = if pose.validate().is_ok() { SampleFlags::VALID } else { SampleFlags::REJECTED_INPUT };
    HandInObject {
        trace: TraceHeader::new(sequence, capture_ns),
        object_id,
        flags,
        object_pose_age_ns: 0,
        pose,
        ..Default::default()
    }
}

fn pose_values(pose: &Pose) -> [f64; 7] {
    let [x, y, z] = pose.translation;
    let [qx, qy, qz, qw] = pose.rotation_xyzw;
    [x, y, z, qx, qy, qz, qw]
}

/// The frames' own answers as arrays (see `Model.predict`).
fn frame_arrays<'py>(py: Python<'py>, predictions: &[GraspPrediction]) -> PyResult<Bound<'py, PyDict>> {
    let valid: Vec<bool> = predictions.iter().map(|p| p.flags.contains(SampleFlags::VALID)).collect();
    let column = |f: &dyn Fn(&GraspCandidate) -> u32| predictions.iter().map(|p| f(&p.best)).collect::<Vec<u32>>();
    let runner = |f: &dyn Fn(&GraspCandidate) -> u32| -> Vec<Vec<u32>> {
        predictions.iter().map(|p| p.runner_ups.iter().map(f).collect()).collect()
    };
    let out = PyDict::new(py);
    out.set_item("valid", PyArray1::from_vec(py, valid))?;
    out.set_item("preshape", PyArray1::from_vec(py, column(&|c| c.preshape)))?;
    out.set_item("cls", PyArray1::from_vec(py, column(&|c| c.cluster)))?;
    out.set_item(
        "probability",
        PyArray1::from_vec(py, predictions.iter().map(|p| p.best.probability).collect::<Vec<f32>>()),
    )?;
    let wrist: Vec<Vec<f64>> = predictions.iter().map(|p| pose_values(&p.best.wrist_pose).to_vec()).collect();
    out.set_item("wrist", PyArray2::from_vec2(py, &wrist).map_err(|e| PyValueError::new_err(e.to_string()))?)?;
    let to_2d = |v: Vec<Vec<u32>>| PyArray2::from_vec2(py, &v).map_err(|e| PyValueError::new_err(e.to_string()));
    out.set_item("runner_up_preshape", to_2d(runner(&|c| c.preshape))?)?;
    out.set_item("runner_up_cls", to_2d(runner(&|c| c.cluster))?)?;
    let probabilities: Vec<Vec<f32>> =
        predictions.iter().map(|p| p.runner_ups.iter().map(|c| c.probability).collect()).collect();
    out.set_item(
        "runner_up_probability",
        PyArray2::from_vec2(py, &probabilities).map_err(|e| PyValueError::new_err(e.to_string()))?,
    )?;
    let wrists: Vec<Vec<Vec<f64>>> = predictions
        .iter()
        .map(|p| p.runner_ups.iter().map(|c| pose_values(&c.wrist_pose).to_vec()).collect())
        .collect();
    out.set_item(
        "runner_up_wrist",
        PyArray3::from_vec3(py, &wrists).map_err(|e| PyValueError::new_err(e.to_string()))?,
    )?;
    Ok(out)
}

/// The reach so far, streaming: push timed hand poses of one object, read what the inference
/// node would publish after each (the onset, the fused pre-shape, the commit, the wrist pose,
/// the time to contact). `reach` is the node's `[nodes.<id>.config.reach]` table as TOML
/// text; left out, the node's defaults.
#[pyclass(module = "mpf")]
struct ReachPredictor {
    predictor: GraspPredictor,
    pushed: u64,
}

#[pymethods]
impl ReachPredictor {
    #[new]
    #[pyo3(signature = (model, reach = None))]
    fn new(model: &Model, reach: Option<&str>) -> PyResult<Self> {
        let config: ReachConfig = match reach {
            None => ReachConfig::default(),
            Some(text) => toml::from_str(text).map_err(|e| PyValueError::new_err(format!("reach: {e}")))?,
        };
        Ok(Self { predictor: model.predictor(config)?, pushed: 0 })
    }

    /// One hand pose (x, y, z, qx, qy, qz, qw in the object's frame) of `object_id`, captured
    /// at `t_ns` (nanoseconds, increasing). `flags`: the sample's flags as the frame
    /// transformer set them (`/transformer/hand_in_object`'s `flags`: 1 = VALID, 2 = STALE,
    /// 4 = REJECTED_INPUT); left out, VALID when the pose is a finite pose with a unit
    /// quaternion. `object_sigma`: the uncertainty of the object pose the hand is expressed in,
    /// as (position sigma in m, rotation sigma in rad) — `/transformer/hand_in_object`'s
    /// `object_translation_sigma_m` and `object_rotation_sigma_rad` with an estimator on the
    /// object; left out, a mocap-tracked object (0, 0). `object_in_world`: the object's pose in
    /// the world (7 values, `/transformer/hand_in_object`'s `object_in_world`), so a moving object
    /// (a hand-over) does not start a reach while the hand rests; left out, the object stands
    /// still. Returns a dict: `valid`, `in_reach`, `at_contact`,
    /// `committed`, `flipped`, `preshape`, `confidence`, `committed_preshape`, `cls`, `flips`,
    /// `wrist` (7 values), `time_to_contact_s` (None when unknown), `reach_start_ns`, and the
    /// frame's own `frame_preshape`, `frame_cls` and `frame_probability`.
    #[pyo3(signature = (t_ns, pose, object_id, flags = None, object_sigma = None, object_in_world = None))]
    #[allow(clippy::too_many_arguments)] // Python's keyword arguments, each optional
    fn push<'py>(
        &mut self,
        py: Python<'py>,
        t_ns: u64,
        pose: [f64; 7],
        object_id: u32,
        flags: Option<u32>,
        object_sigma: Option<(f32, f32)>,
        object_in_world: Option<[f64; 7]>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mut sample = hand_sample(self.pushed, t_ns, &pose, object_id);
        if let Some(flags) = flags {
            sample.flags = SampleFlags::from_bits_retain(flags);
        }
        if let Some((translation_sigma_m, rotation_sigma_rad)) = object_sigma {
            sample.object_translation_sigma_m = translation_sigma_m;
            sample.object_rotation_sigma_rad = rotation_sigma_rad;
        }
        if let Some(o) = object_in_world {
            sample.object_in_world = Pose { translation: [o[0], o[1], o[2]], rotation_xyzw: [o[3], o[4], o[5], o[6]] };
        }
        let p = self.predictor.predict(&sample);
        self.pushed += 1;
        let state = &p.reach;
        let has = |flag: ReachFlags| state.flags.contains(flag);
        let out = PyDict::new(py);
        out.set_item("valid", p.flags.contains(SampleFlags::VALID))?;
        out.set_item("in_reach", has(ReachFlags::IN_REACH))?;
        out.set_item("at_contact", has(ReachFlags::AT_CONTACT))?;
        out.set_item("committed", has(ReachFlags::COMMITTED))?;
        out.set_item("flipped", has(ReachFlags::FLIPPED))?;
        out.set_item("preshape", state.preshape)?;
        out.set_item("confidence", state.preshape_confidence)?;
        out.set_item("committed_preshape", state.committed_preshape)?;
        out.set_item("cls", state.cluster)?;
        out.set_item("flips", state.flips)?;
        out.set_item("wrist", pose_values(&state.wrist_pose).to_vec())?;
        out.set_item("time_to_contact_s", has(ReachFlags::HAS_TIME_TO_CONTACT).then_some(state.time_to_contact_s))?;
        out.set_item("reach_start_ns", state.reach_start_ns)?;
        out.set_item("frame_preshape", p.best.preshape)?;
        out.set_item("frame_cls", p.best.cluster)?;
        out.set_item("frame_probability", p.best.probability)?;
        Ok(out)
    }
}

/// The layout of a field as plain Python values, for `mpf._dtype`: a NumPy format string, or
/// `("array", kind, len)`, or `("record", size, [(name, offset, kind), ...])`.
fn layout_value<'py>(py: Python<'py>, kind: &FieldKind) -> PyResult<Bound<'py, PyAny>> {
    Ok(match kind {
        FieldKind::Scalar(Scalar::U32) => "u4".into_pyobject(py)?.into_any(),
        FieldKind::Scalar(Scalar::U64) => "u8".into_pyobject(py)?.into_any(),
        FieldKind::Scalar(Scalar::F32) => "f4".into_pyobject(py)?.into_any(),
        FieldKind::Scalar(Scalar::F64) => "f8".into_pyobject(py)?.into_any(),
        FieldKind::Scalar(Scalar::Bool) => "?".into_pyobject(py)?.into_any(),
        FieldKind::Name { bytes } => format!("S{bytes}").into_pyobject(py)?.into_any(),
        FieldKind::Array { of, len } => ("array", layout_value(py, of)?, *len).into_pyobject(py)?.into_any(),
        FieldKind::Record(record) => {
            let fields = record
                .fields
                .iter()
                .map(|f| Ok((f.name, f.offset, layout_value(py, &f.kind)?)))
                .collect::<PyResult<Vec<_>>>()?;
            ("record", record.size, fields).into_pyobject(py)?.into_any()
        }
    })
}

/// Every mpf channel of the recording starting at `path` (all its segments) whose MCAP topic
/// is in `topics` (all when None), as raw sample bytes with their layout. `mpf.read_recording`
/// turns them into structured arrays.
#[pyfunction]
#[pyo3(signature = (path, topics = None))]
fn read_sample_tables<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
    topics: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyDict>> {
    let keep = |topic: &str| topics.as_ref().is_none_or(|t| t.iter().any(|k| k == topic));
    let read = py.detach(|| recording_io::read_sample_tables(&path, keep)).map_err(|e| match e {
        recording_io::TablesError::Read(recording_io::ReadError::Io { .. }) => PyOSError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    })?;
    let tables = PyDict::new(py);
    for (topic, table) in read.tables {
        let layout = layout_value(py, &FieldKind::Record(table.layout))?;
        let entry = (
            table.topic_type.type_name(),
            PyArray1::from_vec(py, table.bytes),
            PyArray1::from_vec(py, table.log_time),
            layout,
        );
        tables.set_item(topic, entry)?;
    }
    let lsl = PyDict::new(py);
    for (topic, table) in read.lsl {
        let stream = PyDict::new(py);
        let rows = table.time_ns.len();
        stream.set_item("lsl_time", PyArray1::from_vec(py, table.lsl_time))?;
        stream.set_item("remote_time", PyArray1::from_vec(py, table.remote_time))?;
        stream.set_item("time_ns", PyArray1::from_vec(py, table.time_ns))?;
        stream.set_item("channels", table.channels)?;
        if table.text.is_empty() {
            let values = PyArray1::from_vec(py, table.values).reshape([rows, table.channels])?;
            stream.set_item("values", values)?;
        } else {
            let rows: Vec<Vec<String>> = table.text.chunks(table.channels.max(1)).map(<[String]>::to_vec).collect();
            stream.set_item("values", rows)?;
        }
        lsl.set_item(topic, stream)?;
    }
    let out = PyDict::new(py);
    out.set_item("tables", tables)?;
    out.set_item("lsl", lsl)?;
    out.set_item("other_channels", read.other_channels)?;
    out.set_item("segments", read.segments.iter().map(|p| p.display().to_string()).collect::<Vec<_>>())?;
    out.set_item("damage", read.damage.map(|d| d.to_string()))?;
    out.set_item("metadata", recording_io::run_metadata(&path))?;
    Ok(out)
}

/// One table as `read_sample_tables` gives it: (type name, bytes, log times, layout).
fn table_entry<'py>(py: Python<'py>, ty: TopicType, bytes: Vec<u8>, log_time: Vec<u64>) -> PyResult<Bound<'py, PyAny>> {
    let layout = layout_value(py, &FieldKind::Record(ty.layout()))?;
    Ok((ty.type_name(), PyArray1::from_vec(py, bytes), PyArray1::from_vec(py, log_time), layout)
        .into_pyobject(py)?
        .into_any())
}

/// A synthetic capture session, as `mpf synth` records it (the same options give the same
/// frames), in memory: `/rig/mocap` frames and `/rig/trials` annotations as raw tables, for
/// `mpf.synth` to view as structured arrays.
#[pyfunction]
#[pyo3(signature = (seed = 1, trials = None, objects = None, subjects = 8, rate_hz = 240.0, grasps_per_pair = 100, kinematics = "minimum-jerk"))]
#[allow(clippy::too_many_arguments)] // Python's keyword arguments, one each
fn synth_session<'py>(
    py: Python<'py>,
    seed: u64,
    trials: Option<usize>,
    objects: Option<Vec<String>>,
    subjects: u32,
    rate_hz: f64,
    grasps_per_pair: usize,
    kinematics: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let options = synthetic_rig::SessionOptions {
        seed,
        subjects,
        objects: objects.unwrap_or_default(),
        grasps_per_pair,
        max_trials: trials,
        rate_hz,
        kinematics: synthetic_rig::KinematicFamily::from_name(kinematics).ok_or_else(|| {
            PyValueError::new_err(format!("unknown kinematics `{kinematics}`; use minimum-jerk, human or mixture"))
        })?,
        ..Default::default()
    };
    let catalogue = object_catalogue::Catalogue::ycb();
    let session = synthetic_rig::Session::new(&catalogue, options).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let (frames, frame_times, annotations, annotation_times) = py.detach(|| {
        let (mut frames, mut frame_times, mut annotations, mut annotation_times) = (vec![], vec![], vec![], vec![]);
        for trial in session {
            annotations.extend_from_slice(bytemuck::bytes_of(&trial.annotation));
            annotation_times.push(trial.annotation.rest_start_ns);
            for frame in &trial.frames {
                frames.extend_from_slice(bytemuck::bytes_of(frame));
                frame_times.push(frame.trace.capture_ns);
            }
        }
        (frames, frame_times, annotations, annotation_times)
    });
    let tables = PyDict::new(py);
    tables.set_item("/rig/mocap", table_entry(py, TopicType::MocapFrame, frames, frame_times)?)?;
    tables.set_item("/rig/trials", table_entry(py, TopicType::TrialAnnotation, annotations, annotation_times)?)?;
    let out = PyDict::new(py);
    out.set_item("tables", tables)?;
    out.set_item("lsl", PyDict::new(py))?;
    out.set_item("other_channels", PyDict::new(py))?;
    out.set_item("segments", Vec::<String>::new())?;
    out.set_item("damage", None::<String>)?;
    let metadata = std::collections::BTreeMap::from([
        ("seed".to_string(), seed.to_string()),
        ("preshapes".to_string(), catalogue.preshapes.join(",")),
        ("object_names".to_string(), catalogue.objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(",")),
    ]);
    out.set_item("metadata", metadata)?;
    Ok(out)
}

/// A model's answers along every annotated reach of the recordings at `data`, scored as
/// `mpf eval --model` scores them: the commit rule's figures and each method's by tenth of the
/// reach. `reach` is the node's reach table as TOML text (default: the node's).
#[pyfunction]
#[pyo3(signature = (model, data, reach = None, score_every = 1))]
fn evaluate<'py>(
    py: Python<'py>,
    model: &Model,
    data: Vec<std::path::PathBuf>,
    reach: Option<&str>,
    score_every: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let config: ReachConfig = match reach {
        None => ReachConfig::default(),
        Some(text) => toml::from_str(text).map_err(|e| PyValueError::new_err(format!("reach: {e}")))?,
    };
    let hidden = indicatif::ProgressBar::hidden();
    let (dataset, scored) = py
        .detach(|| {
            let dataset = evaluation::dataset::load_fields(&data, &motion_field::FieldOptions::default(), &hidden)?;
            let objects: std::collections::BTreeSet<u32> = dataset.tracks.iter().map(|t| t.object_id).collect();
            let scored =
                evaluation::experiment::score_model(&model.file, objects, &dataset.tracks, &config, score_every.max(1))
                    .map_err(|e| anyhow::anyhow!("{}: {e}", model.path))?;
            Ok::<_, anyhow::Error>((dataset, scored))
        })
        .map_err(|e| PyValueError::new_err(format!("{e:#}")))?;
    let out = PyDict::new(py);
    out.set_item("trials", scored.trials)?;
    out.set_item("onset_missed", scored.onset_missed)?;
    out.set_item("data_hash", &dataset.hash)?;
    out.set_item("damage", dataset.damage.clone())?;
    let commit = PyDict::new(py);
    commit.set_item("committed", scored.commit.committed_share())?;
    commit.set_item("committed_right", scored.commit.committed_accuracy())?;
    commit.set_item("first_commit_right", scored.commit.first_right as f64 / scored.commit.trials.max(1) as f64)?;
    commit.set_item("median_first_commit", scored.commit.median_commit_at())?;
    commit.set_item("flips_per_reach", scored.commit.flips_per_trial())?;
    commit.set_item("first_commit_at", PyArray1::from_vec(py, scored.commit.commit_at.clone()))?;
    out.set_item("commit", commit)?;
    let methods = PyDict::new(py);
    for (name, method) in grasp_model::METHODS.iter().zip(&scored.methods) {
        if method.overall().samples == 0 {
            continue;
        }
        let by_tenth = PyDict::new(py);
        let tenths = &method.by_tenth;
        by_tenth.set_item("samples", PyArray1::from_vec(py, tenths.iter().map(|t| t.samples).collect::<Vec<_>>()))?;
        let accuracy: Vec<f64> = tenths.iter().map(|t| t.preshape_accuracy()).collect();
        by_tenth.set_item("preshape_accuracy", PyArray1::from_vec(py, accuracy))?;
        by_tenth
            .set_item("error_cm", PyArray1::from_vec(py, tenths.iter().map(|t| t.error_cm()).collect::<Vec<_>>()))?;
        by_tenth.set_item("from_half_accuracy", method.from_tenth(5).preshape_accuracy())?;
        methods.set_item(*name, by_tenth)?;
    }
    out.set_item("methods", methods)?;
    Ok(out)
}

/// The trials of a session's mocap frames (the raw bytes of `mpf.MocapFrame.v1` samples, as
/// `read_recording` or `synth` give them), found and labelled with the protocol at `protocol`
/// as `mpf annotate` finds them. Returns the labelled reaches' annotations as a raw table, every
/// trial found (with its flags), the session's flags and the frame rate.
#[pyfunction]
#[pyo3(signature = (frames, protocol, hand_body = "hand", object_body = "object"))]
fn annotate_frames<'py>(
    py: Python<'py>,
    frames: numpy::PyReadonlyArray1<'py, u8>,
    protocol: std::path::PathBuf,
    hand_body: &str,
    object_body: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let bytes = frames.as_slice().map_err(|e| PyValueError::new_err(format!("frames: {e}")))?;
    let size = std::mem::size_of::<bus_types::MocapFrame>();
    if bytes.len() % size != 0 {
        return Err(PyValueError::new_err(format!(
            "frames: {} bytes is not a whole number of {} mocap frames ({size} bytes each); give the /rig/mocap array",
            bytes.len(),
            TopicType::MocapFrame.type_name()
        )));
    }
    let (_, plan) = capture_protocol::Protocol::load(&protocol).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let frames: Vec<bus_types::MocapFrame> = bytes.chunks_exact(size).map(bytemuck::pod_read_unaligned).collect();
    let mut bodies = capture_protocol::BodyTrack::default();
    for frame in &frames {
        bodies.push(frame, hand_body, object_body);
    }
    bodies.check(hand_body, object_body).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let annotated = py.detach(|| capture_protocol::annotate(&bodies.track, &plan, &Default::default()));
    let (mut table, mut times) = (Vec::new(), Vec::new());
    for (planned, found, _) in annotated.labelled() {
        let a = bodies.annotation(planned, found);
        table.extend_from_slice(bytemuck::bytes_of(&a));
        times.push(a.rest_start_ns);
    }
    let found = pyo3::types::PyList::empty(py);
    let t = &bodies.track.capture_ns;
    for trial in &annotated.trials {
        let entry = PyDict::new(py);
        entry.set_item("planned", trial.planned.as_ref().map(|p| p.index))?;
        entry.set_item("reach_start_ns", trial.frames.map(|f| t[f.reach_start]))?;
        entry.set_item("contact_ns", trial.frames.map(|f| t[f.contact]))?;
        entry.set_item("flags", trial.flags.iter().map(|f| f.code()).collect::<Vec<_>>())?;
        entry.set_item("why", trial.flags.iter().map(|f| f.to_string()).collect::<Vec<_>>())?;
        found.append(entry)?;
    }
    let out = PyDict::new(py);
    out.set_item("trials", table_entry(py, TopicType::TrialAnnotation, table, times)?)?;
    out.set_item("found", found)?;
    out.set_item("flags", annotated.flags.iter().map(|f| f.to_string()).collect::<Vec<_>>())?;
    out.set_item("rate_hz", annotated.rate_hz)?;
    Ok(out)
}

#[pymodule]
fn _mpf(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Model>()?;
    m.add_class::<ReachPredictor>()?;
    m.add_function(wrap_pyfunction!(read_sample_tables, m)?)?;
    m.add_function(wrap_pyfunction!(synth_session, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(annotate_frames, m)?)?;
    Ok(())
}
