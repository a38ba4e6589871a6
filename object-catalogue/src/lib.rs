//! The object catalogue: `data/ycb-objects.toml`, embedded at build time and parsed once.
//!
//! Object ids are indices into [`Catalogue::objects`]; pre-shape ids are indices into
//! [`Catalogue::preshapes`]. Every part of mpf (rig, training, inference) uses these ids.

use serde::Deserialize;

/// The catalogue text shipped with mpf.
pub const DEFAULT_CATALOGUE: &str = include_str!("../../data/ycb-objects.toml");

/// A catalogue file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum CatalogueError {
    #[error("object catalogue: {0}")]
    Toml(#[from] toml::de::Error),
    #[error("object catalogue: object `{object}`: {message}")]
    Object { object: String, message: String },
}

/// The graspable primitive of an object (object frame: origin at the base centre, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Standing cylinder.
    Cylinder {
        diameter: f64,
        height: f64,
    },
    /// Box with x, y horizontal and z up.
    Box {
        x: f64,
        y: f64,
        z: f64,
    },
    /// Cylinder lying along x.
    Lying {
        diameter: f64,
        length: f64,
    },
    Bowl {
        diameter: f64,
        height: f64,
    },
    /// Flat object lying on the table (z thin).
    Flat {
        x: f64,
        y: f64,
        z: f64,
    },
}

impl Shape {
    /// Height of the object's top above the table (m).
    pub fn height(&self) -> f64 {
        match *self {
            Shape::Cylinder { height, .. } | Shape::Bowl { height, .. } => height,
            Shape::Box { z, .. } | Shape::Flat { z, .. } => z,
            Shape::Lying { diameter, .. } => diameter,
        }
    }

    /// Half extents of the bounding box (m), for scene views.
    pub fn half_extents(&self) -> [f64; 3] {
        match *self {
            Shape::Cylinder { diameter, height } | Shape::Bowl { diameter, height } => {
                [diameter / 2.0, diameter / 2.0, height / 2.0]
            }
            Shape::Box { x, y, z } | Shape::Flat { x, y, z } => [x / 2.0, y / 2.0, z / 2.0],
            Shape::Lying { diameter, length } => [length / 2.0, diameter / 2.0, diameter / 2.0],
        }
    }
}

/// One object.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub id: u32,
    pub name: String,
    pub shape: Shape,
    /// A handle on the +x side.
    pub handle: bool,
    /// Pre-shape ids (indices into the catalogue's pre-shapes).
    pub preshapes: Vec<u32>,
}

/// The whole catalogue.
#[derive(Debug, Clone, PartialEq)]
pub struct Catalogue {
    pub preshapes: Vec<String>,
    pub objects: Vec<Object>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileObject {
    name: String,
    shape: String,
    size_mm: Vec<f64>,
    #[serde(default)]
    handle: bool,
    preshapes: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    /// A lab catalogue may leave them out: it uses the shipped pre-shapes.
    #[serde(default)]
    preshapes: Vec<String>,
    object: Vec<FileObject>,
}

impl Catalogue {
    /// The shipped catalogue.
    pub fn ycb() -> Catalogue {
        Catalogue::parse(DEFAULT_CATALOGUE).expect("the shipped catalogue is valid (tested)")
    }

    /// Parses a catalogue text.
    pub fn parse(text: &str) -> Result<Catalogue, CatalogueError> {
        let file: File = toml::from_str(text)?;
        Self::from_file(file, Vec::new())
    }

    /// This catalogue with a lab's own objects added (a file of `[[object]]` tables in the
    /// shipped catalogue's format, pre-shapes named from this one's): their ids follow the
    /// shipped ones, so models and recordings of the shipped objects stay valid.
    pub fn with_lab_objects(&self, text: &str) -> Result<Catalogue, CatalogueError> {
        let mut file: File = toml::from_str(text)?;
        if file.preshapes.is_empty() {
            file.preshapes = self.preshapes.clone();
        } else if file.preshapes != self.preshapes {
            return Err(CatalogueError::Object {
                object: String::new(),
                message: format!(
                    "a lab catalogue's `preshapes` must be the shipped ones ({}), or left out",
                    self.preshapes.join(", ")
                ),
            });
        }
        for o in &file.object {
            if self.object(&o.name).is_some() {
                return Err(CatalogueError::Object {
                    object: o.name.clone(),
                    message: "is already in the shipped catalogue; give the lab's object another name".into(),
                });
            }
        }
        Self::from_file(file, self.objects.clone())
    }

    fn from_file(file: File, mut objects: Vec<Object>) -> Result<Catalogue, CatalogueError> {
        let first_id = objects.len();
        for (index, o) in file.object.into_iter().enumerate() {
            let index = first_id + index;
            let err = |message: String| CatalogueError::Object { object: o.name.clone(), message };
            let mm = |i: usize| o.size_mm.get(i).copied().map(|v| v / 1000.0);
            let need = |n: usize| {
                if o.size_mm.len() == n {
                    Ok(())
                } else {
                    Err(err(format!("shape `{}` takes {n} sizes, found {}", o.shape, o.size_mm.len())))
                }
            };
            let shape = match o.shape.as_str() {
                "cylinder" => {
                    need(2)?;
                    Shape::Cylinder { diameter: mm(0).unwrap(), height: mm(1).unwrap() }
                }
                "bowl" => {
                    need(2)?;
                    Shape::Bowl { diameter: mm(0).unwrap(), height: mm(1).unwrap() }
                }
                "lying" => {
                    need(2)?;
                    Shape::Lying { diameter: mm(0).unwrap(), length: mm(1).unwrap() }
                }
                "box" => {
                    need(3)?;
                    Shape::Box { x: mm(0).unwrap(), y: mm(1).unwrap(), z: mm(2).unwrap() }
                }
                "flat" => {
                    need(3)?;
                    Shape::Flat { x: mm(0).unwrap(), y: mm(1).unwrap(), z: mm(2).unwrap() }
                }
                other => {
                    return Err(err(format!(
                        "unknown shape `{other}`, expected one of: cylinder, box, lying, bowl, flat"
                    )))
                }
            };
            if o.size_mm.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(err("sizes must be positive".into()));
            }
            let mut preshapes = Vec::new();
            for p in &o.preshapes {
                let id = file.preshapes.iter().position(|q| q == p).ok_or_else(|| {
                    err(format!("unknown pre-shape `{p}`, expected one of: {}", file.preshapes.join(", ")))
                })?;
                preshapes.push(id as u32);
            }
            if preshapes.is_empty() {
                return Err(err("an object needs at least one pre-shape".into()));
            }
            objects.push(Object { id: index as u32, name: o.name.clone(), shape, handle: o.handle, preshapes });
        }
        Ok(Catalogue { preshapes: file.preshapes, objects })
    }

    /// The object named `name` (full YCB name, or without its number prefix: `mug`).
    pub fn object(&self, name: &str) -> Option<&Object> {
        self.objects.iter().find(|o| o.name == name || o.name.split_once('_').is_some_and(|(_, short)| short == name))
    }

    /// The name of pre-shape `id`.
    pub fn preshape_name(&self, id: u32) -> &str {
        self.preshapes.get(id as usize).map(String::as_str).unwrap_or("?")
    }

    /// Number of (object, pre-shape) pairs.
    pub fn pair_count(&self) -> usize {
        self.objects.iter().map(|o| o.preshapes.len()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_catalogue_has_19_objects_and_42_pairs() {
        let catalogue = Catalogue::ycb();
        assert_eq!(catalogue.objects.len(), 19);
        assert_eq!(catalogue.pair_count(), 42);
        let mug = catalogue.object("mug").unwrap();
        assert_eq!(mug.name, "025_mug");
        assert!(mug.handle);
        assert_eq!(
            mug.preshapes.iter().map(|p| catalogue.preshape_name(*p)).collect::<Vec<_>>(),
            ["power", "hook", "pinch"]
        );
        assert_eq!(mug.shape, Shape::Cylinder { diameter: 0.080, height: 0.082 });
    }

    #[test]
    fn bad_catalogues_name_the_object() {
        let text = "preshapes = [\"power\"]\n[[object]]\nname = \"x\"\nshape = \"cone\"\nsize_mm = [1, 2]\npreshapes = [\"power\"]\n";
        assert!(Catalogue::parse(text).unwrap_err().to_string().contains("object `x`: unknown shape `cone`"));
        let text = "preshapes = [\"power\"]\n[[object]]\nname = \"y\"\nshape = \"box\"\nsize_mm = [1, 2]\npreshapes = [\"grip\"]\n";
        assert!(Catalogue::parse(text).unwrap_err().to_string().contains("takes 3 sizes"));
    }
}
