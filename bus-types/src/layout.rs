//! Where each field of a sample type sits in its `#[repr(C)]` bytes, under the name its JSON
//! view gives it: what a reader of raw samples (a NumPy structured dtype, a columnar table)
//! needs to map them without a hand-written mirror.
//!
//! The layout is a visit of the same field list as the JSON view (`json/views.rs`), so a field
//! cannot be named one way in a recording and another in a table. Reserved words have no entry
//! (they are gaps); a filled array is the whole fixed array plus its count, named `n_<key>` as
//! the struct names it. Values computed for JSON readers (`derived`) are not stored, so they
//! have no entry either.

/// A number as it is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scalar {
    U32,
    U64,
    F32,
    F64,
    /// One byte, 0 or 1.
    Bool,
}

impl Scalar {
    /// Its size in bytes.
    pub fn size(self) -> usize {
        match self {
            Scalar::Bool => 1,
            Scalar::U32 | Scalar::F32 => 4,
            Scalar::U64 | Scalar::F64 => 8,
        }
    }
}

/// What one field holds.
#[derive(Clone, Debug, PartialEq)]
pub enum FieldKind {
    Scalar(Scalar),
    /// A UTF-8 name in a fixed byte array, zero-padded.
    Name {
        bytes: usize,
    },
    /// A fixed array of `len` entries.
    Array {
        of: Box<FieldKind>,
        len: usize,
    },
    Record(RecordLayout),
}

impl FieldKind {
    /// Its size in bytes.
    pub fn size(&self) -> usize {
        match self {
            FieldKind::Scalar(s) => s.size(),
            FieldKind::Name { bytes } => *bytes,
            FieldKind::Array { of, len } => of.size() * len,
            FieldKind::Record(r) => r.size,
        }
    }
}

/// One named field at its byte offset in the record.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldLayout {
    pub name: &'static str,
    pub offset: usize,
    pub kind: FieldKind,
}

/// A record's fields, in the order its field list gives them, and its whole size (gaps
/// included).
#[derive(Clone, Debug, PartialEq)]
pub struct RecordLayout {
    pub size: usize,
    pub fields: Vec<FieldLayout>,
}

#[cfg(test)]
mod tests {
    use crate::{BusSample, TopicType, TopicTypeVisitor};
    use serde_json::Value;

    /// The value of a field read from the raw bytes at the layout's offsets, as the JSON view
    /// writes it (a filled array as its filled prefix; a NaN as null).
    fn value_at(kind: &super::FieldKind, bytes: &[u8]) -> Value {
        use super::{FieldKind, Scalar};
        let word = |n: usize| -> [u8; 8] {
            let mut w = [0; 8];
            w[..n].copy_from_slice(&bytes[..n]);
            w
        };
        match kind {
            FieldKind::Scalar(Scalar::U32) => u32::from_ne_bytes(word(4)[..4].try_into().unwrap()).into(),
            FieldKind::Scalar(Scalar::U64) => u64::from_ne_bytes(word(8)).into(),
            FieldKind::Scalar(Scalar::F32) => {
                let v = f32::from_ne_bytes(word(4)[..4].try_into().unwrap());
                serde_json::Number::from_f64(v as f64).map_or(Value::Null, Value::Number)
            }
            FieldKind::Scalar(Scalar::F64) => {
                serde_json::Number::from_f64(f64::from_ne_bytes(word(8))).map_or(Value::Null, Value::Number)
            }
            FieldKind::Scalar(Scalar::Bool) => (bytes[0] != 0).into(),
            FieldKind::Name { bytes: n } => {
                let raw = &bytes[..*n];
                let end = raw.iter().position(|&b| b == 0).unwrap_or(*n);
                String::from_utf8_lossy(&raw[..end]).into_owned().into()
            }
            FieldKind::Array { of, len } => {
                (0..*len).map(|i| value_at(of, &bytes[i * of.size()..])).collect::<Vec<_>>().into()
            }
            FieldKind::Record(record) => {
                let mut map = serde_json::Map::new();
                for f in &record.fields {
                    map.insert(f.name.into(), value_at(&f.kind, &bytes[f.offset..]));
                }
                // A filled array's count says how much of it the view writes.
                for f in &record.fields {
                    if let Some(key) = f.name.strip_prefix("n_") {
                        let count = map[f.name].as_u64().unwrap() as usize;
                        if let Some(Value::Array(items)) = map.get_mut(key) {
                            items.truncate(count);
                        }
                        map.remove(f.name);
                    }
                }
                Value::Object(map)
            }
        }
    }

    /// Removes what the view computes but does not store (`valid` of a body).
    fn without_derived(value: &mut Value) {
        match value {
            Value::Object(map) => {
                if map.contains_key("mean_error_m") {
                    map.remove("valid");
                }
                map.values_mut().for_each(without_derived);
            }
            Value::Array(items) => items.iter_mut().for_each(without_derived),
            _ => {}
        }
    }

    struct Check;
    impl TopicTypeVisitor for Check {
        type Output = ();
        fn visit<T: BusSample>(self) {
            let layout = T::layout();
            assert_eq!(layout.size, core::mem::size_of::<T>(), "{}", T::TOPIC_TYPE);
            // A sample with every byte distinct from its neighbours, so a wrong offset reads a
            // different value: built from the JSON view of bytes that count up.
            let mut bytes = vec![0u8; layout.size];
            for (i, b) in bytes.iter_mut().enumerate() {
                *b = (i % 251) as u8 + 1;
            }
            let mut sample: T = *bytemuck::from_bytes(&bytes);
            // Counts within their arrays, names valid UTF-8: round-trip through JSON.
            let mut json = sample.to_json();
            normalise(&mut json);
            sample = T::from_json(&json).unwrap_or_else(|e| panic!("{}: {e}", T::TOPIC_TYPE));
            let mut expected = sample.to_json();
            without_derived(&mut expected);
            let read = value_at(&super::FieldKind::Record(layout), bytemuck::bytes_of(&sample));
            assert_eq!(read, expected, "{}: the layout reads other values than the view", T::TOPIC_TYPE);
        }
    }

    /// Makes a JSON view of arbitrary bytes a valid one: counts in range, names printable.
    fn normalise(value: &mut Value) {
        match value {
            Value::Object(map) => {
                if let Some(Value::String(name)) = map.get_mut("name") {
                    *name = "body".into();
                }
                if let Some(Value::String(node)) = map.get_mut("node") {
                    *node = "node".into();
                }
                // Filled arrays: two entries, so the count is neither 0 nor the capacity.
                for key in ["bodies", "stamps"] {
                    if let Some(Value::Array(items)) = map.get_mut(key) {
                        items.truncate(2);
                    }
                }
                map.values_mut().for_each(normalise);
            }
            Value::Array(items) => items.iter_mut().for_each(normalise),
            _ => {}
        }
    }

    #[test]
    fn every_field_of_every_type_is_read_at_its_offset() {
        for ty in TopicType::ALL {
            ty.visit(Check);
        }
    }

    #[test]
    fn fields_do_not_overlap_and_fit_the_record() {
        fn check(record: &super::RecordLayout, path: &str) {
            let mut spans: Vec<(usize, usize, &str)> =
                record.fields.iter().map(|f| (f.offset, f.offset + f.kind.size(), f.name)).collect();
            spans.sort();
            for pair in spans.windows(2) {
                assert!(pair[0].1 <= pair[1].0, "{path}: {} overlaps {}", pair[0].2, pair[1].2);
            }
            assert!(spans.last().is_none_or(|s| s.1 <= record.size), "{path}: past the end");
            for f in &record.fields {
                if let super::FieldKind::Record(inner) = &f.kind {
                    check(inner, &format!("{path}.{}", f.name));
                }
            }
        }
        for ty in TopicType::ALL {
            check(&ty.layout(), ty.name());
        }
    }
}
