//! C3D written (`mpf synth --format c3d`, the importer's tests): a header, a parameter section
//! and the frames, in integer or float storage.

use super::parameters::BLOCK;

/// How [`write_c3d`] stores the points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// 16-bit integers at 0.1 mm.
    Integer,
    Float,
}

/// Writes marker positions (metres, Z-up; `None` for a missing marker, written with a residual
/// of -1) as an Intel C3D file in millimetres, with `analog_channels` zero analog channels at the
/// frame rate: the tests' stand-in for a take exported by a vendor's software.
pub fn write_c3d(
    out: &mut impl std::io::Write,
    labels: &[String],
    frames: &[Vec<Option<[f64; 3]>>],
    rate_hz: f64,
    storage: Storage,
    analog_channels: usize,
) -> std::io::Result<()> {
    let scale: f32 = if storage == Storage::Float { -0.1 } else { 0.1 };
    let n = labels.len();
    let frames_n = frames.len();
    let (section, data_block) = parameter_section(labels, frames_n, rate_hz, scale, analog_channels);
    let blocks = section.len() / BLOCK as usize;
    let mut head = vec![0u8; BLOCK as usize];
    head[0] = 2;
    head[1] = 0x50;
    head[2..4].copy_from_slice(&(n as u16).to_le_bytes());
    head[4..6].copy_from_slice(&(analog_channels as u16).to_le_bytes());
    head[6..8].copy_from_slice(&1u16.to_le_bytes());
    head[8..10].copy_from_slice(&(frames_n.min(65535) as u16).to_le_bytes());
    head[12..16].copy_from_slice(&scale.to_le_bytes());
    head[16..18].copy_from_slice(&data_block.to_le_bytes());
    head[18..20].copy_from_slice(&1u16.to_le_bytes());
    head[20..24].copy_from_slice(&(rate_hz as f32).to_le_bytes());
    out.write_all(&head)?;
    out.write_all(&section)?;
    let mut row = Vec::new();
    for markers in frames {
        row.clear();
        for m in 0..n {
            let point = markers.get(m).copied().flatten();
            let mm = point.map(|p| p.map(|v| v * 1000.0));
            match storage {
                Storage::Float => {
                    let v = mm.unwrap_or([0.0; 3]);
                    for x in v {
                        row.extend((x as f32).to_le_bytes());
                    }
                    row.extend((if point.is_some() { 0.0f32 } else { -1.0 }).to_le_bytes());
                }
                Storage::Integer => {
                    let v = mm.unwrap_or([0.0; 3]);
                    for x in v {
                        row.extend((((x / 0.1).round()).clamp(-32768.0, 32767.0) as i16).to_le_bytes());
                    }
                    row.extend((if point.is_some() { 0i16 } else { -1 }).to_le_bytes());
                }
            }
        }
        let word = if storage == Storage::Float { 4 } else { 2 };
        row.extend(std::iter::repeat_n(0u8, analog_channels * word));
        out.write_all(&row)?;
    }
    let written = BLOCK as usize * (1 + blocks) + row.len() * frames_n;
    let pad = written.div_ceil(BLOCK as usize) * BLOCK as usize - written;
    out.write_all(&vec![0u8; pad])
}

/// The parameter section [`write_c3d`] writes (whole blocks), and the data's first block.
fn parameter_section(
    labels: &[String],
    frames_n: usize,
    rate_hz: f64,
    scale: f32,
    analog_channels: usize,
) -> (Vec<u8>, u16) {
    let n = labels.len();
    let width = labels.iter().map(String::len).max().unwrap_or(1).max(1);
    let mut section = vec![0u8, 0x50, 0, 84];
    let group = |s: &mut Vec<u8>, id: i8, name: &str| {
        s.extend([name.len() as u8, id as u8]);
        s.extend(name.as_bytes());
        s.extend(3i16.to_le_bytes());
        s.push(0);
    };
    let parameter = |s: &mut Vec<u8>, group: i8, name: &str, kind: i8, dims: &[usize], data: &[u8]| {
        s.extend([name.len() as u8, group as u8]);
        s.extend(name.as_bytes());
        let next = 2 + 2 + dims.len() + data.len() + 1;
        s.extend((next as i16).to_le_bytes());
        s.extend([kind as u8, dims.len() as u8]);
        s.extend(dims.iter().map(|&d| d as u8));
        s.extend(data);
        s.push(0);
    };
    group(&mut section, -1, "POINT");
    group(&mut section, -2, "ANALOG");
    parameter(&mut section, 1, "USED", 2, &[], &(n as i16).to_le_bytes());
    parameter(&mut section, 1, "SCALE", 4, &[], &scale.to_le_bytes());
    parameter(&mut section, 1, "RATE", 4, &[], &(rate_hz as f32).to_le_bytes());
    parameter(&mut section, 1, "FRAMES", 2, &[], &(frames_n.min(65535) as u16).to_le_bytes());
    let mut label_bytes = Vec::with_capacity(width * n);
    for label in labels {
        label_bytes.extend(format!("{label:<width$}").as_bytes());
    }
    parameter(&mut section, 1, "LABELS", -1, &[width, n], &label_bytes);
    parameter(&mut section, 1, "UNITS", -1, &[2], b"mm");
    parameter(&mut section, 2, "USED", 2, &[], &(analog_channels as i16).to_le_bytes());
    parameter(&mut section, 2, "RATE", 4, &[], &(rate_hz as f32).to_le_bytes());
    // DATA_START last, once the section's length is known: its value is fixed below.
    let data_start_at = section.len() + 2 + "DATA_START".len() + 2 + 2;
    parameter(&mut section, 1, "DATA_START", 2, &[], &0i16.to_le_bytes());
    // The last record's offset is 0: the walk ends there.
    let last = data_start_at - 4;
    section[last..last + 2].copy_from_slice(&0i16.to_le_bytes());
    let blocks = section.len().div_ceil(BLOCK as usize);
    section[2] = blocks as u8;
    let data_block = 2 + blocks as u16;
    section[data_start_at..data_start_at + 2].copy_from_slice(&(data_block as i16).to_le_bytes());
    section.resize(blocks * BLOCK as usize, 0);
    (section, data_block)
}
