//! The parameter section: how the file stores numbers (its processor type), the records of
//! groups and parameters, walked once into `GROUP:NAME` -> parameter.

use std::collections::BTreeMap;

/// A parameter read as characters that the file stores as another type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("is of type {kind}, not characters")]
pub struct NotCharacters {
    /// The type the file gives it: 1 byte, 2 integer, 4 float.
    pub kind: i8,
}

pub(super) const BLOCK: u64 = 512;

/// How the file's numbers are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Processor {
    Intel,
    Dec,
    Mips,
}

impl Processor {
    pub(super) fn from_code(code: u8) -> Option<Self> {
        match code {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Mips),
            _ => None,
        }
    }

    pub(super) fn i16(self, b: &[u8]) -> i16 {
        match self {
            Processor::Mips => i16::from_be_bytes([b[0], b[1]]),
            _ => i16::from_le_bytes([b[0], b[1]]),
        }
    }

    pub(super) fn u16(self, b: &[u8]) -> u16 {
        self.i16(b) as u16
    }

    pub(super) fn f32(self, b: &[u8]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            Processor::Mips => f32::from_be_bytes([b[0], b[1], b[2], b[3]]),
            // VAX F: the 16-bit halves swapped, and an exponent bias two above IEEE's.
            Processor::Dec => f32::from_le_bytes([b[2], b[3], b[0], b[1]]) / 4.0,
        }
    }
}

/// One parameter as the file holds it.
#[derive(Debug, Clone)]
pub struct Parameter {
    /// -1 char, 1 byte, 2 integer, 4 float.
    pub kind: i8,
    pub dims: Vec<usize>,
    pub data: Vec<u8>,
    /// Byte offset of its record in the file.
    pub offset: u64,
}

/// The parameter section: `GROUP:NAME` (upper case) to its parameter.
#[derive(Debug, Clone, Default)]
pub struct Parameters {
    pub by_name: BTreeMap<String, Parameter>,
    pub processor: Option<Processor>,
    /// Where the walk stopped early, and why.
    pub damage: Option<String>,
}

impl Parameters {
    /// Walks the section's records (`section` starts at file offset `base`).
    pub fn parse(section: &[u8], base: u64, processor: Processor) -> Self {
        let mut out = Parameters { processor: Some(processor), ..Default::default() };
        let mut groups: BTreeMap<u8, String> = BTreeMap::new();
        let mut pending: Vec<(i8, String, Parameter)> = Vec::new();
        let mut p = 4usize;
        loop {
            match record(section, p, processor) {
                Ok(None) => break,
                Ok(Some(r)) => {
                    let offset = base + p as u64;
                    match r.body {
                        RecordBody::Group => {
                            // A group's id is negative; -128 has no positive twin, and no parameter names it.
                            groups.insert(r.id.unsigned_abs(), r.name);
                        }
                        RecordBody::Parameter { kind, dims, data } => {
                            pending.push((r.id, r.name, Parameter { kind, dims, data, offset }));
                        }
                    }
                    match r.next {
                        Some(next) if next > p => p = next,
                        _ => break,
                    }
                }
                Err(why) => {
                    out.damage = Some(format!("byte {}: {why}", base + p as u64));
                    break;
                }
            }
        }
        for (group, name, parameter) in pending {
            let group = groups.get(&group.unsigned_abs()).cloned().unwrap_or_else(|| format!("GROUP{group}"));
            out.by_name.insert(format!("{group}:{name}"), parameter);
        }
        out
    }

    pub fn get(&self, name: &str) -> Option<&Parameter> {
        self.by_name.get(name)
    }

    /// An integer parameter's first value, read unsigned (C3D counts past 32767 so).
    pub(super) fn count(&self, name: &str) -> Option<u64> {
        let p = self.get(name)?;
        let processor = self.processor?;
        match p.kind {
            2 if p.data.len() >= 2 => Some(u64::from(processor.u16(&p.data))),
            4 if p.data.len() >= 4 => {
                let v = processor.f32(&p.data);
                (v.is_finite() && v >= 0.0).then_some(v as u64)
            }
            1 if !p.data.is_empty() => Some(u64::from(p.data[0])),
            _ => None,
        }
    }

    pub(super) fn float(&self, name: &str) -> Option<f32> {
        let p = self.get(name)?;
        let processor = self.processor?;
        match p.kind {
            4 if p.data.len() >= 4 => Some(processor.f32(&p.data)),
            2 if p.data.len() >= 2 => Some(f32::from(processor.i16(&p.data))),
            _ => None,
        }
    }

    /// A character parameter as its strings (one per column of its first dimension), trimmed.
    pub fn strings(&self, name: &str) -> Result<Option<Vec<String>>, NotCharacters> {
        let Some(p) = self.get(name) else { return Ok(None) };
        if p.kind != -1 {
            return Err(NotCharacters { kind: p.kind });
        }
        let width = p.dims.first().copied().unwrap_or(p.data.len()).max(1);
        if p.dims.len() <= 1 {
            return Ok(Some(vec![text(&p.data)]));
        }
        Ok(Some(p.data.chunks(width).map(text).collect()))
    }
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).trim_matches(|c: char| c.is_whitespace() || c == '\0').to_string()
}

enum RecordBody {
    Group,
    Parameter { kind: i8, dims: Vec<usize>, data: Vec<u8> },
}

struct Record {
    id: i8,
    name: String,
    /// The next record's start, `None` for the last.
    next: Option<usize>,
    body: RecordBody,
}

/// The record at `p`; `None` at the section's end marker.
fn record(s: &[u8], p: usize, processor: Processor) -> Result<Option<Record>, String> {
    let byte = |i: usize| s.get(i).copied().ok_or_else(|| "a record runs past the parameter section".to_string());
    let length = usize::from((byte(p)? as i8).unsigned_abs());
    let id = byte(p + 1)? as i8;
    if length == 0 || id == 0 {
        return Ok(None);
    }
    let name_end = p + 2 + length;
    let name = text(s.get(p + 2..name_end).ok_or("a name runs past the parameter section")?).to_ascii_uppercase();
    let q = name_end;
    let offset = processor.i16(s.get(q..q + 2).ok_or("an offset runs past the parameter section")?);
    let next = (offset > 0).then(|| q + offset as usize);
    if id < 0 {
        return Ok(Some(Record { id, name, next, body: RecordBody::Group }));
    }
    let kind = byte(q + 2)? as i8;
    if ![-1, 1, 2, 4].contains(&kind) {
        return Err(format!("parameter {name} has data type {kind}, not -1, 1, 2 or 4"));
    }
    let ndims = usize::from(byte(q + 3)?);
    let dims: Vec<usize> = (0..ndims).map(|d| byte(q + 4 + d).map(usize::from)).collect::<Result<_, _>>()?;
    let start = q + 4 + ndims;
    // 255 dimensions of 255 overflow any integer: the product is checked, then bounded by the section.
    let size = dims
        .iter()
        .try_fold(usize::from(kind.unsigned_abs()), |n, &d| n.checked_mul(d))
        .filter(|&n| start.checked_add(n).is_some_and(|end| end <= s.len()))
        .ok_or_else(|| format!("parameter {name}'s data runs past the section"))?;
    let data = &s[start..start + size];
    Ok(Some(Record { id, name, next, body: RecordBody::Parameter { kind, dims, data: data.to_vec() } }))
}
