//! Model files come from outside (a lab's own training, a download, a disk that went bad):
//! loading one never panics, and a file that loads answers every input with the dimensions it
//! declares (its weights finite). Half the inputs are taken as raw files; the other half corrupt a valid model's
//! bytes, so the fuzzer reaches past the safetensors header into the tensors and metadata.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mpfnet::checkpoint::{InputKind, ModelFile, ObjectModel};
use mpfnet::{Network, SequenceHead, TrainConfig};
use std::sync::OnceLock;

fn valid_model() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let object = ObjectModel {
            object_id: 13,
            object_name: "025_mug".into(),
            network: Network::new(&[7, 6, 6, 4], 1),
            input_mean: vec![0.1; 7],
            input_std: vec![2.0; 7],
            class_preshape: vec![0, 0, 1, 1],
            class_cluster: vec![0, 1, 0, 1],
            class_translation: vec![[0.1, 0.0, 0.05]; 4],
            class_rotation: vec![[0.0, 0.0, 0.0, 1.0]; 4],
            sequence: Some(SequenceHead {
                network: Network::new(&[16, 5, 13], 2),
                window: "fuzz".into(),
                input_mean: vec![0.0; 16],
                input_std: vec![1.0; 16],
                target_mean: vec![0.0; 9],
                target_std: vec![1.0; 9],
            }),
        };
        let file = ModelFile {
            input: InputKind::SevenD,
            k: 2,
            preshapes: vec!["power".into(), "hook".into()],
            objects: vec![object],
            train_config: TrainConfig::default(),
            dataset_hash: "seed".into(),
            notes: Default::default(),
        };
        file.to_bytes().expect("a valid model serialises")
    })
}

fuzz_target!(|data: &[u8]| {
    let bytes: Vec<u8> = match data.split_first() {
        Some((&mode, rest)) if mode & 1 == 1 => {
            // Corrupt a valid file: each pair (offset, value) overwrites one byte.
            let mut bytes = valid_model().to_vec();
            for pair in rest.chunks_exact(3) {
                let at = u16::from_le_bytes([pair[0], pair[1]]) as usize % bytes.len();
                bytes[at] = pair[2];
            }
            bytes
        }
        _ => data.to_vec(),
    };
    if let Ok(model) = ModelFile::from_bytes(&bytes) {
        let mut scratch = (Vec::new(), Vec::new());
        for object in &model.objects {
            let x = vec![0.5f32; model.input.dims()];
            let out = object.network.forward_one(&object.normalise(&x), &mut scratch);
            assert_eq!(out.len(), object.classes(), "the network's outputs are its classes");
            // (Finite weights can still overflow; the inference node sends such outputs without
            // VALID, so only the dimensions are a contract here.)
            if let Some(head) = &object.sequence {
                let x = vec![0.5f32; head.input_mean.len()];
                let out = head.network.forward_one(&head.normalise(&x), &mut scratch);
                assert_eq!(out.len(), object.classes() + head.target_mean.len());
            }
        }
    }
});
