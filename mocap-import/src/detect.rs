//! The format of a take from its first bytes, so `mpf import` and `mpf inspect` need not be told.

use crate::c3d::C3dReader;
use crate::motive_csv::MotiveCsv;
use crate::qtm_tsv::QtmTsv;
use crate::take::{TakeFormat, TakeReader, UpAxis};
use crate::ImportError;
use std::io::Read;
use std::path::Path;

/// The format of the take at `path`, from its content: a C3D header's key byte, Motive's
/// `Format Version` row, QTM's `NO_OF_FRAMES` line. A file that is none of them is refused with
/// what was found, never guessed.
pub fn detect(path: &Path) -> Result<TakeFormat, ImportError> {
    let name = path.display().to_string();
    let mut head = Vec::with_capacity(512);
    std::fs::File::open(path)
        .and_then(|f| f.take(512).read_to_end(&mut head))
        .map_err(|e| ImportError::io(&name, &e))?;
    let text = String::from_utf8_lossy(&head);
    let text = text.trim_start_matches('\u{feff}');
    if text.starts_with("Format Version,") || text.starts_with("\"Format Version\",") {
        return Ok(TakeFormat::MotiveCsv);
    }
    if text.starts_with("NO_OF_FRAMES\t") {
        return Ok(TakeFormat::QtmTsv);
    }
    if head.len() >= 2 && head[1] == 0x50 && head[0] >= 1 {
        return Ok(TakeFormat::C3d);
    }
    let first: String = text.lines().next().unwrap_or("").chars().take(40).collect();
    Err(ImportError::file(
        &name,
        format!(
            "not a take mpf can read: it starts `{}`, not as a Motive CSV (`Format Version,`), a QTM TSV (`NO_OF_FRAMES`) or a C3D file (byte 1 = 0x50); name the format if it is one of them",
            first.escape_debug()
        ),
    ))
}

/// Opens the take at `path` as `format` (found from the content when `None`), with its usual
/// up axis unless `up` is given.
pub fn open_take(
    path: &Path,
    format: Option<TakeFormat>,
    up: Option<UpAxis>,
) -> Result<Box<dyn TakeReader>, ImportError> {
    let format = match format {
        Some(f) => f,
        None => detect(path)?,
    };
    let up = up.or(Some(format.usual_up()));
    Ok(match format {
        TakeFormat::MotiveCsv => Box::new(MotiveCsv::open(path, up)?),
        TakeFormat::C3d => Box::new(C3dReader::open(path, up)?),
        TakeFormat::QtmTsv => Box::new(QtmTsv::open(path, up)?),
    })
}
