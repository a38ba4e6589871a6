//! The protocol file.
//!
//! ```toml
//! [protocol]
//! name = "pilot"
//! subjects = [1, 2]
//! objects = ["mug", "tomato_soup_can"]
//! preshapes = ["power", "hook"]   # optional: each object's own pre-shapes otherwise
//! repetitions = 2
//! order = "blocked"               # or "random" (seeded, shuffled within each subject)
//! seed = 1
//! rest_s = 1.0                    # rest before each reach
//! hold_s = 0.5                    # hold at contact
//! catalogue = "lab-objects.toml"  # optional: a lab's own objects
//!
//! [[trial]]                       # optional: an explicit list instead, in order
//! subject = 1
//! object = "mug"
//! preshape = "hook"
//! ```

use object_catalogue::Catalogue;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// A protocol that could not be used; `location` is `file:line:column`.
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    #[error("{location}: {message}")]
    At { location: String, message: String },
    #[error("{file}: {message}")]
    File { file: String, message: String },
}

/// The order trials are run in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Order {
    /// Subject by subject, object by object, pre-shape by pre-shape, repetitions together.
    #[default]
    Blocked,
    /// Shuffled within each subject (seeded).
    Random,
}

/// One trial as the protocol plans it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlannedTrial {
    /// Position in the session (0-based).
    pub index: u32,
    pub subject: u32,
    pub object_id: u32,
    pub preshape: u32,
}

/// A parsed, checked and expanded protocol.
#[derive(Debug, Clone)]
pub struct Protocol {
    pub name: String,
    pub rest_s: f64,
    pub hold_s: f64,
    /// The catalogue the object ids index (shipped, plus the lab's objects).
    pub catalogue: Catalogue,
    pub trials: Vec<PlannedTrial>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    protocol: Header,
    #[serde(default)]
    trial: Vec<FileTrial>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    name: String,
    #[serde(default)]
    subjects: Vec<u32>,
    #[serde(default)]
    objects: Vec<toml::Spanned<String>>,
    #[serde(default)]
    preshapes: Vec<toml::Spanned<String>>,
    #[serde(default = "one")]
    repetitions: u32,
    #[serde(default)]
    order: Order,
    #[serde(default = "one_u64")]
    seed: u64,
    #[serde(default = "default_rest_s")]
    rest_s: f64,
    #[serde(default = "default_hold_s")]
    hold_s: f64,
    #[serde(default)]
    catalogue: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileTrial {
    subject: u32,
    object: toml::Spanned<String>,
    preshape: toml::Spanned<String>,
}

fn one() -> u32 {
    1
}
fn one_u64() -> u64 {
    1
}
fn default_rest_s() -> f64 {
    1.0
}
fn default_hold_s() -> f64 {
    0.5
}

/// `file:line:column` of a byte offset.
fn location(file: &str, text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map(|l| l.chars().count()).unwrap_or(0) + 1;
    format!("{file}:{line}:{column}")
}

/// The protocol file being parsed, for errors that name it.
#[derive(Clone, Copy)]
struct Source<'a> {
    file: &'a str,
    text: &'a str,
}

impl Source<'_> {
    /// An error at a place in the file (`file:line:column`).
    fn at(&self, span: Range<usize>, message: String) -> ProtocolError {
        ProtocolError::At { location: location(self.file, self.text, span.start), message }
    }

    /// An error of the file as a whole.
    fn error(&self, message: String) -> ProtocolError {
        ProtocolError::File { file: self.file.to_string(), message }
    }
}

/// The shipped catalogue, with the lab's objects when the protocol names a lab catalogue.
fn protocol_catalogue(header: &Header, lab_catalogue: Option<&str>, file: &str) -> Result<Catalogue, ProtocolError> {
    let shipped = Catalogue::ycb();
    match (&header.catalogue, lab_catalogue) {
        (None, _) => Ok(shipped),
        (Some(name), Some(lab)) => shipped.with_lab_objects(lab).map_err(|e| ProtocolError::File {
            file: name.clone(),
            message: format!("{e} (the lab catalogue the protocol {file} names)"),
        }),
        (Some(name), None) => Err(ProtocolError::File {
            file: file.to_string(),
            message: format!("names the lab catalogue `{name}`, which was not read"),
        }),
    }
}

/// Object and pre-shape names of a protocol file, resolved against its catalogue.
struct Names<'a> {
    catalogue: &'a Catalogue,
    source: Source<'a>,
}

impl Names<'_> {
    fn object_id(&self, name: &toml::Spanned<String>) -> Result<u32, ProtocolError> {
        let catalogue = self.catalogue;
        catalogue.object(name.get_ref()).map(|o| o.id).ok_or_else(|| {
            let known: Vec<&str> = catalogue.objects.iter().map(|o| o.name.as_str()).collect();
            self.source.at(
                name.span(),
                format!(
                    "unknown object `{}`; add it to a lab catalogue (`catalogue = \"lab-objects.toml\"`) or use one of: {}",
                    name.get_ref(),
                    known.join(", ")
                ),
            )
        })
    }

    /// A pre-shape by name; with `object`, one that object is grasped with.
    fn preshape_id(&self, name: &toml::Spanned<String>, object: Option<u32>) -> Result<u32, ProtocolError> {
        let catalogue = self.catalogue;
        let id = catalogue.preshapes.iter().position(|p| p == name.get_ref()).ok_or_else(|| {
            let message =
                format!("unknown pre-shape `{}`, expected one of: {}", name.get_ref(), catalogue.preshapes.join(", "));
            self.source.at(name.span(), message)
        })? as u32;
        if let Some(object) = object.map(|o| &catalogue.objects[o as usize]) {
            if !object.preshapes.contains(&id) {
                let allowed: Vec<&str> = object.preshapes.iter().map(|p| catalogue.preshape_name(*p)).collect();
                let message = format!(
                    "`{}` is not grasped with `{}`; its pre-shapes: {}",
                    object.name,
                    name.get_ref(),
                    allowed.join(", ")
                );
                return Err(self.source.at(name.span(), message));
            }
        }
        Ok(id)
    }

    /// `[[trial]]` tables, in file order.
    fn listed_trials(&self, listed: &[FileTrial]) -> Result<Vec<PlannedTrial>, ProtocolError> {
        let mut trials = Vec::new();
        for t in listed {
            let object = self.object_id(&t.object)?;
            let preshape = self.preshape_id(&t.preshape, Some(object))?;
            trials.push(PlannedTrial { index: trials.len() as u32, subject: t.subject, object_id: object, preshape });
        }
        Ok(trials)
    }

    /// The trials `[protocol]` asks for: per subject a block of every object with each of its
    /// wanted pre-shapes, `repetitions` times, shuffled by `seed` when `order = "random"`.
    fn generated_trials(&self, header: &Header) -> Result<Vec<PlannedTrial>, ProtocolError> {
        if header.subjects.is_empty() || header.objects.is_empty() {
            return Err(self.source.error(
                "a protocol needs `subjects` and `objects` in [protocol], or a list of [[trial]] tables".into(),
            ));
        }
        let objects = header.objects.iter().map(|o| self.object_id(o)).collect::<Result<Vec<_>, _>>()?;
        let wanted = header.preshapes.iter().map(|p| self.preshape_id(p, None)).collect::<Result<Vec<_>, _>>()?;
        let mut rng = seeded::Rng::derive(header.seed, "capture-protocol", 0);
        let mut trials = Vec::new();
        for &subject in &header.subjects {
            let mut block = Vec::new();
            for &object in &objects {
                for &preshape in &self.catalogue.objects[object as usize].preshapes {
                    if wanted.is_empty() || wanted.contains(&preshape) {
                        block.extend(std::iter::repeat_n((object, preshape), header.repetitions as usize));
                    }
                }
            }
            if header.order == Order::Random {
                rng.shuffle(&mut block);
            }
            for (object_id, preshape) in block {
                trials.push(PlannedTrial { index: trials.len() as u32, subject, object_id, preshape });
            }
        }
        if trials.is_empty() {
            return Err(self
                .source
                .error("no object is grasped with any of the protocol's `preshapes`: no trials".into()));
        }
        Ok(trials)
    }
}

impl Protocol {
    /// Parses `text` (named `file` in errors); `lab_catalogue` is the text of the file the
    /// Reads a protocol file and the lab catalogue it names (beside it): its text and the plan.
    pub fn load(path: &std::path::Path) -> Result<(String, Protocol), ProtocolError> {
        let shown = path.display().to_string();
        let read = |p: &std::path::Path, what: &str| {
            std::fs::read_to_string(p).map_err(|e| ProtocolError::File {
                file: p.display().to_string(),
                message: format!("cannot read {what}: {e}"),
            })
        };
        let text = read(path, "the protocol")?;
        let lab = match Protocol::catalogue_file(&text) {
            Some(name) => {
                Some(read(&path.parent().unwrap_or(std::path::Path::new(".")).join(&name), "the lab catalogue")?)
            }
            None => None,
        };
        let protocol = Protocol::parse(&shown, &text, lab.as_deref())?;
        Ok((text, protocol))
    }

    /// protocol's `catalogue` names, when it names one (see [`Protocol::catalogue_file`]).
    pub fn parse(file: &str, text: &str, lab_catalogue: Option<&str>) -> Result<Protocol, ProtocolError> {
        let source = Source { file, text };
        let parsed: File = toml::from_str(text).map_err(|e| match e.span() {
            Some(span) => source.at(span, e.message().to_string()),
            None => source.error(e.to_string()),
        })?;
        let header = parsed.protocol;
        let catalogue = protocol_catalogue(&header, lab_catalogue, file)?;
        for (value, name, lo, hi) in [(header.rest_s, "rest_s", 0.0, 60.0), (header.hold_s, "hold_s", 0.0, 60.0)] {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(source.error(format!("`{name}` = {value} is out of range: expected {lo} to {hi} s")));
            }
        }
        let names = Names { catalogue: &catalogue, source };
        let trials = match parsed.trial.is_empty() {
            false => names.listed_trials(&parsed.trial)?,
            true => names.generated_trials(&header)?,
        };
        Ok(Protocol { name: header.name, rest_s: header.rest_s, hold_s: header.hold_s, catalogue, trials })
    }

    /// The lab catalogue file a protocol's text names, if any (read it and pass it to
    /// [`Protocol::parse`]); `None` also when the text does not parse (parse reports that).
    pub fn catalogue_file(text: &str) -> Option<String> {
        let value: toml::Value = toml::from_str(text).ok()?;
        value.get("protocol")?.get("catalogue")?.as_str().map(String::from)
    }

    /// The protocol as a file of explicit trials, in order (what `mpf synth --protocol-out`
    /// writes for the session it generated).
    pub fn to_toml(&self) -> String {
        let mut text = format!(
            "# The capture protocol: every trial in the order it was run.\n[protocol]\nname = \"{}\"\nrest_s = {}\nhold_s = {}\n",
            self.name, self.rest_s, self.hold_s
        );
        for t in &self.trials {
            let object = &self.catalogue.objects[t.object_id as usize].name;
            text.push_str(&format!(
                "\n[[trial]]\nsubject = {}\nobject = \"{object}\"\npreshape = \"{}\"\n",
                t.subject,
                self.catalogue.preshape_name(t.preshape)
            ));
        }
        text
    }
}

/// Tests' protocol of a synthetic session: its trials, in order, as planned.
#[cfg(test)]
pub(crate) fn rig_protocol(trials: &[synthetic_rig::TrialRecording]) -> Protocol {
    let planned = trials
        .iter()
        .enumerate()
        .map(|(i, t)| PlannedTrial {
            index: i as u32,
            subject: t.annotation.subject,
            object_id: t.annotation.object_id,
            preshape: t.annotation.preshape,
        })
        .collect();
    Protocol { name: "rig".into(), rest_s: 1.0, hold_s: 0.5, catalogue: Catalogue::ycb(), trials: planned }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_blocked_protocol_expands_in_order_and_a_random_one_is_seeded() {
        let text =
            "[protocol]\nname = \"p\"\nsubjects = [1, 2]\nobjects = [\"mug\", \"tomato_soup_can\"]\nrepetitions = 2\n";
        let blocked = Protocol::parse("p.toml", text, None).unwrap();
        let catalogue = Catalogue::ycb();
        let mug = catalogue.object("mug").unwrap();
        let can = catalogue.object("tomato_soup_can").unwrap();
        let per_subject = 2 * (mug.preshapes.len() + can.preshapes.len());
        assert_eq!(blocked.trials.len(), 2 * per_subject);
        assert_eq!((blocked.trials[0].subject, blocked.trials[0].object_id), (1, mug.id));
        assert_eq!(blocked.trials[0].preshape, blocked.trials[1].preshape, "repetitions together");
        assert_eq!(blocked.trials[per_subject].subject, 2);
        let random =
            Protocol::parse("p.toml", &text.replace("repetitions", "order = \"random\"\nrepetitions"), None).unwrap();
        assert_ne!(random.trials, blocked.trials);
        assert_eq!(random.trials.len(), blocked.trials.len());
        assert!(random.trials[..per_subject].iter().all(|t| t.subject == 1), "shuffled within a subject");
        // Round trip through the explicit form.
        let again = Protocol::parse("q.toml", &random.to_toml(), None).unwrap();
        assert_eq!(again.trials, random.trials);
    }

    #[test]
    fn errors_name_the_file_line_and_column_and_what_to_do() {
        let text = "[protocol]\nname = \"p\"\nsubjects = [1]\nobjects = [\"mug\", \"teapot\"]\n";
        let error = Protocol::parse("p.toml", text, None).unwrap_err().to_string();
        assert!(error.starts_with("p.toml:4:19: unknown object `teapot`; add it to a lab catalogue"), "{error}");
        let text = "[protocol]\nname = \"p\"\n\n[[trial]]\nsubject = 1\nobject = \"mug\"\npreshape = \"spherical\"\n";
        let error = Protocol::parse("p.toml", text, None).unwrap_err().to_string();
        assert!(error.starts_with("p.toml:7:12: `025_mug` is not grasped with `spherical`"), "{error}");
        let error =
            Protocol::parse("p.toml", "[protocol]\nname = \"p\"\nsubject = [1]\n", None).unwrap_err().to_string();
        assert!(error.starts_with("p.toml:3:1: unknown field `subject`"), "{error}");
        let lab = "[[object]]\nname = \"lab_teapot\"\nshape = \"cylinder\"\nsize_mm = [120, 150]\npreshapes = [\"power\", \"hook\"]\n";
        let text = "[protocol]\nname = \"p\"\nsubjects = [1]\nobjects = [\"lab_teapot\"]\ncatalogue = \"lab.toml\"\n";
        assert_eq!(Protocol::catalogue_file(text).as_deref(), Some("lab.toml"));
        let with_lab = Protocol::parse("p.toml", text, Some(lab)).unwrap();
        assert_eq!(with_lab.trials.len(), 2);
        assert_eq!(with_lab.trials[0].object_id, 19, "after the 19 shipped objects");
    }
}
