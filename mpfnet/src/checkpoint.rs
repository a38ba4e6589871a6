//! One safetensors file holds every object's network and everything needed to use it: the
//! input kind and normalisation, the classes (pre-shape, cluster, wrist pose), the pre-shape
//! names, the training config and the hash of the dataset it was trained on.
//!
//! Tensors (row-major, as safetensors stores them): `obj{id}.layer{l}.weight` [out, in] and
//! `.bias` [out] (f32), `obj{id}.input_mean` / `.input_std` [in], `obj{id}.class_preshape` /
//! `.class_cluster` [M] (u32), `obj{id}.class_translation` [M, 3], `.class_rotation` [M, 4]
//! (x y z w). Metadata: `format = mpf.mpfnet.v1`, `input = 3d | 7d`, `k`, `preshapes`,
//! `objects`, `train_config`, `dataset_hash` and free-form `notes`.

use crate::network::{Linear, Network};
use crate::train::TrainConfig;
use faer::Mat;
use safetensors::tensor::{Dtype, TensorView};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

pub const FORMAT: &str = "mpf.mpfnet.v1";

/// 3-D (translation) or 7-D (quaternion + translation) input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    ThreeD,
    SevenD,
}

impl InputKind {
    pub fn dims(self) -> usize {
        match self {
            InputKind::ThreeD => 3,
            InputKind::SevenD => 7,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            InputKind::ThreeD => "3d",
            InputKind::SevenD => "7d",
        }
    }
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "3d" | "3" => Some(InputKind::ThreeD),
            "7d" | "7" => Some(InputKind::SevenD),
            _ => None,
        }
    }
}

/// One object's network and classes.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectModel {
    pub object_id: u32,
    pub object_name: String,
    pub network: Network,
    pub input_mean: Vec<f32>,
    pub input_std: Vec<f32>,
    pub class_preshape: Vec<u32>,
    pub class_cluster: Vec<u32>,
    pub class_translation: Vec<[f32; 3]>,
    pub class_rotation: Vec<[f32; 4]>,
    /// The sequence head, if the model has one: a joint network over a window of the reach
    /// (its own inputs), with the same classes first and regressed outputs after them.
    pub sequence: Option<SequenceHead>,
}

/// A joint network over a window input: `classes` logits, then regressed values.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceHead {
    pub network: Network,
    /// The name of the window input it was trained on (the code that computes it checks it;
    /// empty in files written before windows were named).
    pub window: String,
    pub input_mean: Vec<f32>,
    pub input_std: Vec<f32>,
    /// Normalisation of the regressed outputs (the network predicts `(y - mean) / std`).
    pub target_mean: Vec<f32>,
    pub target_std: Vec<f32>,
}

impl SequenceHead {
    pub fn normalise(&self, raw: &[f32]) -> Vec<f32> {
        raw.iter().zip(&self.input_mean).zip(&self.input_std).map(|((x, m), s)| (x - m) / s).collect()
    }

    fn check_values(&self) -> Result<(), String> {
        for (l, layer) in self.network.layers.iter().enumerate() {
            for j in 0..layer.weight.ncols() {
                for i in 0..layer.weight.nrows() {
                    if !layer.weight[(i, j)].is_finite() {
                        return Err(format!("sequence layer {l} weight [{i}, {j}] is {}", layer.weight[(i, j)]));
                    }
                }
            }
            if let Some(b) = layer.bias.iter().find(|b| !b.is_finite()) {
                return Err(format!("sequence layer {l} bias holds {b}"));
            }
        }
        for (name, values) in [("input_mean", &self.input_mean), ("target_mean", &self.target_mean)] {
            if let Some(v) = values.iter().find(|v| !v.is_finite()) {
                return Err(format!("sequence {name} holds {v}"));
            }
        }
        for (name, values) in [("input_std", &self.input_std), ("target_std", &self.target_std)] {
            if let Some(v) = values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(format!("sequence {name} holds {v}, expected positive scales"));
            }
        }
        Ok(())
    }
}

impl ObjectModel {
    /// Normalises a raw input.
    pub fn normalise(&self, raw: &[f32]) -> Vec<f32> {
        raw.iter().zip(&self.input_mean).zip(&self.input_std).map(|((x, m), s)| (x - m) / s).collect()
    }

    pub fn classes(&self) -> usize {
        self.class_preshape.len()
    }

    /// Every number a prediction is made from is finite, every scale positive and every class
    /// rotation a unit quaternion: a corrupted file is refused at load, not turned into NaN
    /// predictions. Names the first bad value.
    fn check_values(&self) -> Result<(), String> {
        let first_bad = |values: &[f32], what: &str| match values.iter().position(|v| !v.is_finite()) {
            Some(i) => Err(format!("{what}[{i}] is {}", values[i])),
            None => Ok(()),
        };
        for (l, layer) in self.network.layers.iter().enumerate() {
            let weight = &layer.weight;
            for j in 0..weight.ncols() {
                for i in 0..weight.nrows() {
                    let v = weight[(i, j)];
                    if !v.is_finite() {
                        return Err(format!("layer {l} weight [{i}, {j}] is {v}"));
                    }
                }
            }
            first_bad(&layer.bias, &format!("layer {l} bias"))?;
        }
        first_bad(&self.input_mean, "input_mean")?;
        if let Some(i) = self.input_std.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(format!("input_std[{i}] is {}, expected a positive scale", self.input_std[i]));
        }
        for (c, t) in self.class_translation.iter().enumerate() {
            first_bad(t, &format!("class {c} translation"))?;
        }
        for (c, q) in self.class_rotation.iter().enumerate() {
            let norm = q.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt();
            if !(norm - 1.0).abs().lt(&1e-3) {
                return Err(format!("class {c} rotation {q:?} is not a unit quaternion (norm {norm})"));
            }
        }
        match &self.sequence {
            Some(head) => head.check_values(),
            None => Ok(()),
        }
    }
}

/// A whole model file.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFile {
    pub input: InputKind,
    pub k: usize,
    pub preshapes: Vec<String>,
    pub objects: Vec<ObjectModel>,
    pub train_config: TrainConfig,
    pub dataset_hash: String,
    pub notes: BTreeMap<String, String>,
}

/// A model file that cannot be used; names the file and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read model {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a safetensors model: {message}")]
    Format { path: PathBuf, message: String },
    #[error("model {path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("cannot write model {path}: {source}")]
    Encode { path: PathBuf, source: EncodeError },
}

fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn u32_bytes(values: &[u32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

type Buffers = Vec<(String, Dtype, Vec<usize>, Vec<u8>)>;

/// A network's layers as `{prefix}.layer{l}.weight` (row-major) and `.bias` tensors.
fn push_network(buffers: &mut Buffers, prefix: &str, network: &Network) {
    for (l, layer) in network.layers.iter().enumerate() {
        let (rows, cols) = (layer.outputs(), layer.inputs());
        let row_major: Vec<f32> =
            (0..rows).flat_map(|i| (0..cols).map(move |j| (i, j))).map(|(i, j)| layer.weight[(i, j)]).collect();
        buffers.push((format!("{prefix}.layer{l}.weight"), Dtype::F32, vec![rows, cols], f32_bytes(&row_major)));
        buffers.push((format!("{prefix}.layer{l}.bias"), Dtype::F32, vec![rows], f32_bytes(&layer.bias)));
    }
}

/// The same safetensors file with its JSON header's keys sorted: safetensors writes the
/// metadata from a `HashMap`, whose order changes from one call to the next, so the same model
/// gave different bytes. The header stays padded with spaces to a multiple of 8 bytes, as
/// safetensors pads it; the tensor offsets are relative to its end, so they still hold.
fn canonical_header(bytes: Vec<u8>) -> Result<Vec<u8>, String> {
    fn sorted(value: serde_json::Value) -> serde_json::Value {
        match value {
            serde_json::Value::Object(map) => {
                let ordered: BTreeMap<String, serde_json::Value> =
                    map.into_iter().map(|(k, v)| (k, sorted(v))).collect();
                serde_json::Value::Object(ordered.into_iter().collect())
            }
            other => other,
        }
    }
    let length = bytes.get(..8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize);
    let Some(header) = length.and_then(|n| bytes.get(8..8 + n)) else {
        return Err("safetensors wrote no header".into());
    };
    let value: serde_json::Value = serde_json::from_slice(header).map_err(|e| e.to_string())?;
    let mut text = serde_json::to_vec(&sorted(value)).map_err(|e| e.to_string())?;
    while text.len() % 8 != 0 {
        text.push(b' ');
    }
    let rest = &bytes[8 + header.len()..];
    let mut out = Vec::with_capacity(8 + text.len() + rest.len());
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(rest);
    Ok(out)
}

impl ModelFile {
    /// Serialises to safetensors bytes (the same model, the same bytes).
    pub fn to_bytes(&self) -> Result<Vec<u8>, EncodeError> {
        let mut buffers: Buffers = Vec::new();
        let mut objects_meta = Vec::new();
        for o in &self.objects {
            let p = format!("obj{}", o.object_id);
            push_network(&mut buffers, &p, &o.network);
            let m = o.classes();
            buffers.push((format!("{p}.input_mean"), Dtype::F32, vec![o.input_mean.len()], f32_bytes(&o.input_mean)));
            buffers.push((format!("{p}.input_std"), Dtype::F32, vec![o.input_std.len()], f32_bytes(&o.input_std)));
            buffers.push((format!("{p}.class_preshape"), Dtype::U32, vec![m], u32_bytes(&o.class_preshape)));
            buffers.push((format!("{p}.class_cluster"), Dtype::U32, vec![m], u32_bytes(&o.class_cluster)));
            buffers.push((
                format!("{p}.class_translation"),
                Dtype::F32,
                vec![m, 3],
                f32_bytes(&o.class_translation.concat()),
            ));
            buffers.push((
                format!("{p}.class_rotation"),
                Dtype::F32,
                vec![m, 4],
                f32_bytes(&o.class_rotation.concat()),
            ));
            let mut meta = serde_json::json!({ "id": o.object_id, "name": o.object_name, "layers": o.network.layers.len(), "classes": m });
            if let Some(head) = &o.sequence {
                push_network(&mut buffers, &format!("{p}.seq"), &head.network);
                for (name, values) in [
                    ("input_mean", &head.input_mean),
                    ("input_std", &head.input_std),
                    ("target_mean", &head.target_mean),
                    ("target_std", &head.target_std),
                ] {
                    buffers.push((format!("{p}.seq.{name}"), Dtype::F32, vec![values.len()], f32_bytes(values)));
                }
                meta["sequence_layers"] = head.network.layers.len().into();
                meta["sequence_window"] = head.window.clone().into();
            }
            objects_meta.push(meta);
        }
        let mut views = Vec::new();
        for (name, dtype, shape, bytes) in &buffers {
            views.push((
                name.clone(),
                TensorView::new(*dtype, shape.clone(), bytes).map_err(|e| EncodeError(e.to_string()))?,
            ));
        }
        let mut metadata = HashMap::new();
        metadata.insert("format".into(), FORMAT.into());
        metadata.insert("input".into(), self.input.name().into());
        metadata.insert("k".into(), self.k.to_string());
        metadata.insert("preshapes".into(), serde_json::to_string(&self.preshapes).unwrap_or_default());
        metadata.insert("objects".into(), serde_json::Value::Array(objects_meta).to_string());
        metadata.insert("train_config".into(), serde_json::to_string(&self.train_config).unwrap_or_default());
        metadata.insert("dataset_hash".into(), self.dataset_hash.clone());
        metadata.insert("notes".into(), serde_json::to_string(&self.notes).unwrap_or_default());
        let bytes = safetensors::serialize(views, Some(metadata)).map_err(|e| EncodeError(e.to_string()))?;
        canonical_header(bytes).map_err(EncodeError)
    }

    /// Writes the file.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let bytes = self.to_bytes().map_err(|source| CheckpointError::Encode { path: path.to_path_buf(), source })?;
        std::fs::write(path, bytes).map_err(|source| CheckpointError::Io { path: path.to_path_buf(), source })
    }

    /// Reads and checks a file: every dimension must chain, and match the input kind.
    ///
    /// ```no_run
    /// use mpfnet::checkpoint::ModelFile;
    ///
    /// let model = ModelFile::load(std::path::Path::new("models/mpfnet-7d-k100.safetensors"))?;
    /// let mug = model.object(13).expect("the model knows the mug");
    /// let mut scratch = (Vec::new(), Vec::new());
    /// let logits = mug.network.forward_one(&mug.normalise(&[0.0; 7]), &mut scratch);
    /// assert_eq!(logits.len(), mug.classes());
    /// # Ok::<(), mpfnet::checkpoint::CheckpointError>(())
    /// ```
    pub fn load(path: &Path) -> Result<ModelFile, CheckpointError> {
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io { path: path.to_path_buf(), source })?;
        Self::from_bytes(&bytes).map_err(|e| match e {
            ModelBytesError::NotThisFormat(message) => CheckpointError::Format { path: path.to_path_buf(), message },
            ModelBytesError::Inconsistent(message) => CheckpointError::Invalid { path: path.to_path_buf(), message },
        })
    }

    /// Parses and checks bytes: the metadata, then each object's tensors in turn.
    pub fn from_bytes(bytes: &[u8]) -> Result<ModelFile, ModelBytesError> {
        let not_ours = |e: safetensors::SafeTensorError| ModelBytesError::NotThisFormat(e.to_string());
        let tensors = safetensors::SafeTensors::deserialize(bytes).map_err(not_ours)?;
        let (_, header) = safetensors::SafeTensors::read_metadata(bytes).map_err(not_ours)?;
        let meta = Metadata::read(header.metadata().clone().unwrap_or_default())?;
        let reader = TensorReader { tensors: &tensors };
        let objects = meta
            .objects
            .iter()
            .map(|entry| reader.object(entry, meta.input, meta.preshapes.len()))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ModelFile {
            input: meta.input,
            k: meta.k,
            preshapes: meta.preshapes,
            objects,
            train_config: meta.train_config,
            dataset_hash: meta.dataset_hash,
            notes: meta.notes,
        })
    }

    /// The model of object `id`.
    pub fn object(&self, id: u32) -> Option<&ObjectModel> {
        self.objects.iter().find(|o| o.object_id == id)
    }
}

/// Why bytes are not a usable model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelBytesError {
    /// Not a safetensors file of this format.
    #[error("{0}")]
    NotThisFormat(String),
    /// This format, but its content does not hold together (dimensions, classes, values).
    #[error("{0}")]
    Inconsistent(String),
}

/// A model that safetensors could not encode (a tensor view it refused).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cannot encode the model: {0}")]
pub struct EncodeError(String);

/// A model file's metadata, parsed: everything but the tensors.
struct Metadata {
    input: InputKind,
    k: usize,
    preshapes: Vec<String>,
    train_config: TrainConfig,
    notes: BTreeMap<String, String>,
    objects: Vec<serde_json::Value>,
    dataset_hash: String,
}

impl Metadata {
    fn read(meta: HashMap<String, String>) -> Result<Self, ModelBytesError> {
        use ModelBytesError::{Inconsistent, NotThisFormat};
        let get =
            |key: &str| meta.get(key).cloned().ok_or_else(|| NotThisFormat(format!("metadata `{key}` is missing")));
        let format = get("format")?;
        if format != FORMAT {
            return Err(NotThisFormat(format!("format `{format}` is not {FORMAT}")));
        }
        let input_text = get("input")?;
        let input = InputKind::parse(&input_text)
            .ok_or_else(|| Inconsistent(format!("unknown input kind `{input_text}`, expected 3d or 7d")))?;
        let k: usize = get("k")?.parse().map_err(|_| Inconsistent("metadata `k` is not a number".to_string()))?;
        let json = |key: &str| -> Result<String, ModelBytesError> { get(key) };
        let preshapes = serde_json::from_str(&json("preshapes")?)
            .map_err(|e| Inconsistent(format!("metadata `preshapes`: {e}")))?;
        let train_config = serde_json::from_str(&json("train_config")?)
            .map_err(|e| Inconsistent(format!("metadata `train_config`: {e}")))?;
        let objects =
            serde_json::from_str(&json("objects")?).map_err(|e| Inconsistent(format!("metadata `objects`: {e}")))?;
        Ok(Self {
            input,
            k,
            preshapes,
            train_config,
            notes: meta.get("notes").and_then(|n| serde_json::from_str(n).ok()).unwrap_or_default(),
            objects,
            dataset_hash: meta.get("dataset_hash").cloned().unwrap_or_default(),
        })
    }
}

/// Reads one model's tensors by name, checking each one's type and shape.
struct TensorReader<'a, 'data> {
    tensors: &'a safetensors::SafeTensors<'data>,
}

impl TensorReader<'_, '_> {
    fn tensor(&self, name: &str) -> Result<TensorView<'_>, ModelBytesError> {
        self.tensors.tensor(name).map_err(|_| ModelBytesError::Inconsistent(format!("tensor `{name}` is missing")))
    }

    fn f32s(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, ModelBytesError> {
        let t = self.tensor(name)?;
        if t.dtype() != Dtype::F32 || t.shape() != shape {
            let found = format!("{:?} {:?}", t.dtype(), t.shape());
            return Err(ModelBytesError::Inconsistent(format!("tensor `{name}` is {found}, expected F32 {shape:?}")));
        }
        Ok(t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    fn u32s(&self, name: &str, len: usize) -> Result<Vec<u32>, ModelBytesError> {
        let t = self.tensor(name)?;
        if t.dtype() != Dtype::U32 || t.shape() != [len] {
            let found = format!("{:?} {:?}", t.dtype(), t.shape());
            return Err(ModelBytesError::Inconsistent(format!("tensor `{name}` is {found}, expected U32 [{len}]")));
        }
        Ok(t.data().chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    /// `n_layers` layers under `prefix`, each taking the previous one's outputs (the first takes
    /// `inputs`); `mismatch` words the error for a layer whose input width is wrong.
    fn network(
        &self,
        prefix: &str,
        n_layers: usize,
        inputs: usize,
        mismatch: impl Fn(usize, &[usize], usize) -> String,
    ) -> Result<Network, ModelBytesError> {
        let mut layers = Vec::with_capacity(n_layers);
        let mut expected = inputs;
        for l in 0..n_layers {
            let wname = format!("{prefix}.layer{l}.weight");
            let shape = self.tensor(&wname)?.shape().to_vec();
            if shape.len() != 2 || shape[1] != expected {
                return Err(ModelBytesError::Inconsistent(mismatch(l, &shape, expected)));
            }
            let (rows, cols) = (shape[0], shape[1]);
            let w = self.f32s(&wname, &[rows, cols])?;
            let bias = self.f32s(&format!("{prefix}.layer{l}.bias"), &[rows])?;
            layers.push(Linear { weight: Mat::from_fn(rows, cols, |i, j| w[i * cols + j]), bias });
            expected = rows;
        }
        Ok(Network { layers })
    }

    /// One object's network, classes and sequence head, from its metadata entry.
    fn object(
        &self,
        entry: &serde_json::Value,
        input: InputKind,
        preshapes: usize,
    ) -> Result<ObjectModel, ModelBytesError> {
        use ModelBytesError::Inconsistent;
        let id = entry["id"].as_u64().ok_or_else(|| Inconsistent("an object entry has no id".to_string()))? as u32;
        let name = entry["name"].as_str().unwrap_or("").to_string();
        let p = format!("obj{id}");
        let n_layers = entry["layers"].as_u64().unwrap_or(0) as usize;
        let network = self.network(&p, n_layers, input.dims(), |l, shape, expected| {
            format!("object {id} ({name}): layer {l} weight is {shape:?}, but its input has {expected} values (input kind {})", input.name())
        })?;
        let Some(m) = network.layers.last().map(|layer| layer.outputs()) else {
            return Err(Inconsistent(format!("object {id} ({name}) has no layers")));
        };
        let class_preshape = self
            .u32s(&format!("{p}.class_preshape"), m)
            .map_err(|e| Inconsistent(format!("object {id} ({name}): the network has {m} outputs but {e}")))?;
        if let Some(bad) = class_preshape.iter().find(|&&c| c as usize >= preshapes) {
            return Err(Inconsistent(format!(
                "object {id} ({name}): pre-shape {bad} is not among the {preshapes} named"
            )));
        }
        let translation = self.f32s(&format!("{p}.class_translation"), &[m, 3])?;
        let rotation = self.f32s(&format!("{p}.class_rotation"), &[m, 4])?;
        let sequence = self.sequence_head(entry, id, &name, m)?;
        let object = ObjectModel {
            object_id: id,
            network,
            input_mean: self.f32s(&format!("{p}.input_mean"), &[input.dims()])?,
            input_std: self.f32s(&format!("{p}.input_std"), &[input.dims()])?,
            class_preshape,
            class_cluster: self.u32s(&format!("{p}.class_cluster"), m)?,
            class_translation: translation.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
            class_rotation: rotation.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect(),
            sequence,
            object_name: name,
        };
        object.check_values().map_err(|msg| Inconsistent(format!("object {id} ({}): {msg}", object.object_name)))?;
        Ok(object)
    }

    /// The object's sequence head, if its entry names one; its outputs hold the `classes`
    /// logits first and at least one regressed value after them.
    fn sequence_head(
        &self,
        entry: &serde_json::Value,
        id: u32,
        name: &str,
        classes: usize,
    ) -> Result<Option<SequenceHead>, ModelBytesError> {
        use ModelBytesError::Inconsistent;
        let n_layers = entry["sequence_layers"].as_u64().unwrap_or(0) as usize;
        if n_layers == 0 {
            return Ok(None);
        }
        let sp = format!("obj{id}.seq");
        let inputs = self
            .tensor(&format!("{sp}.input_mean"))
            .map(|t| t.shape().first().copied().unwrap_or(0))
            .map_err(|_| Inconsistent(format!("object {id} ({name}): tensor `{sp}.input_mean` is missing")))?;
        let network = self.network(&sp, n_layers, inputs, |l, shape, expected| {
            format!("object {id} ({name}): sequence layer {l} weight is {shape:?}, but its input has {expected} values")
        })?;
        let outputs = network.layers.last().map_or(inputs, |layer| layer.outputs());
        if outputs <= classes {
            return Err(Inconsistent(format!(
                "object {id} ({name}): the sequence head has {outputs} outputs, not the {classes} classes and its regressed values"
            )));
        }
        let regressed = outputs - classes;
        Ok(Some(SequenceHead {
            network,
            window: entry["sequence_window"].as_str().unwrap_or_default().to_string(),
            input_mean: self.f32s(&format!("{sp}.input_mean"), &[inputs])?,
            input_std: self.f32s(&format!("{sp}.input_std"), &[inputs])?,
            target_mean: self.f32s(&format!("{sp}.target_mean"), &[regressed])?,
            target_std: self.f32s(&format!("{sp}.target_std"), &[regressed])?,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> ModelFile {
        let network = Network::new(&[7, 16, 16, 16, 16, 4], 1);
        let object = ObjectModel {
            object_id: 13,
            object_name: "025_mug".into(),
            network,
            input_mean: vec![0.1; 7],
            input_std: vec![2.0; 7],
            class_preshape: vec![0, 0, 1, 1],
            class_cluster: vec![0, 1, 0, 1],
            class_translation: vec![[0.1, 0.0, 0.05]; 4],
            class_rotation: vec![[0.0, 0.0, 0.0, 1.0]; 4],
            sequence: None,
        };
        ModelFile {
            input: InputKind::SevenD,
            k: 2,
            preshapes: vec!["power".into(), "hook".into()],
            objects: vec![object],
            train_config: TrainConfig::default(),
            dataset_hash: "abc".into(),
            notes: BTreeMap::from([("noise".into(), "none".into())]),
        }
    }

    #[test]
    fn round_trips_exactly() {
        let m = model();
        let back = ModelFile::from_bytes(&m.to_bytes().unwrap()).unwrap();
        assert_eq!(back, m);
        // The same model, the same bytes, whatever order safetensors put its metadata in.
        let first = m.to_bytes().unwrap();
        for _ in 0..8 {
            assert_eq!(m.to_bytes().unwrap(), first);
        }
        // With a sequence head (16 inputs, 4 classes + 9 regressed outputs).
        let mut m = model();
        m.objects[0].sequence = Some(SequenceHead {
            network: Network::new(&[16, 8, 8, 13], 2),
            window: "test-window".into(),
            input_mean: vec![0.5; 16],
            input_std: vec![2.0; 16],
            target_mean: vec![0.1; 9],
            target_std: vec![0.3; 9],
        });
        let back = ModelFile::from_bytes(&m.to_bytes().unwrap()).unwrap();
        assert_eq!(back, m);
        // A head whose outputs do not hold the classes is refused.
        m.objects[0].sequence.as_mut().unwrap().network = Network::new(&[16, 8, 3], 2);
        m.objects[0].sequence.as_mut().unwrap().target_mean = vec![];
        m.objects[0].sequence.as_mut().unwrap().target_std = vec![];
        let err = ModelFile::from_bytes(&m.to_bytes().unwrap()).unwrap_err().to_string();
        assert!(err.contains("the sequence head has 3 outputs"), "{err}");
    }

    #[test]
    fn a_model_whose_dimensions_do_not_match_is_refused_with_a_reason() {
        let mut m = model();
        m.input = InputKind::ThreeD; // weights take 7 inputs
        let err = ModelFile::from_bytes(&m.to_bytes().unwrap()).unwrap_err().to_string();
        assert!(err.contains("layer 0 weight is [16, 7], but its input has 3 values"), "{err}");
        let mut m = model();
        m.objects[0].class_preshape.pop();
        m.objects[0].class_cluster.pop();
        m.objects[0].class_translation.pop();
        m.objects[0].class_rotation.pop();
        let err = ModelFile::from_bytes(&m.to_bytes().unwrap()).unwrap_err().to_string();
        assert!(err.contains("the network has 4 outputs"), "{err}");
        assert!(matches!(ModelFile::from_bytes(b"not a model"), Err(ModelBytesError::NotThisFormat(_))));
    }

    #[test]
    fn corrupted_values_are_refused_at_load_naming_the_value() {
        type Corrupt = fn(&mut ObjectModel);
        let cases: [(Corrupt, &str); 4] = [
            (|o| o.network.layers[2].weight[(3, 5)] = f32::NAN, "layer 2 weight [3, 5] is NaN"),
            (|o| o.network.layers[4].bias[1] = f32::INFINITY, "layer 4 bias[1] is inf"),
            (|o| o.input_std[6] = 0.0, "input_std[6] is 0"),
            (|o| o.class_rotation[3] = [0.0, 0.0, 0.0, 2.0], "class 3 rotation"),
        ];
        for (corrupt, expected) in cases {
            let mut m = model();
            corrupt(&mut m.objects[0]);
            let err = ModelFile::from_bytes(&m.to_bytes().unwrap()).unwrap_err().to_string();
            assert!(err.contains("object 13 (025_mug)") && err.contains(expected), "{err}");
        }
    }
}
