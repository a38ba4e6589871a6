//! Rigid bodies solved from markers. A marker set (TOML, `[body.<name>] markers = [...]`) says
//! which markers form each body, by name or by glob (`"Subject:STYL*"`, so one set fits every
//! subject of a session). Each body's pose is solved per frame by Kabsch: the rotation and
//! translation that best map the body's marker template onto the markers seen, with the RMS
//! residual kept as its mean error. A body with fewer than three markers seen, or a residual
//! above the limit, is untracked in that frame (counted, never invented).
//!
//! The body frame: the set may give each marker's position in the body (`local_mm`);
//! otherwise the first frame that sees every marker of the body defines it (origin at their
//! centroid, axes the world's).

use crate::take::BodySample;
use crate::ImportError;
use bus_types::Pose;
use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::collections::BTreeMap;

/// `[body.<name>]` tables: which markers form each body.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MarkerSet {
    pub body: BTreeMap<String, BodyMarkers>,
    /// Largest RMS marker residual (mm) of a pose still called tracked (default 5).
    #[serde(default = "five")]
    pub max_residual_mm: f64,
}

fn five() -> f64 {
    5.0
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BodyMarkers {
    /// Marker names or globs (`*` any run, `?` one character); each must match one marker.
    pub markers: Vec<String>,
    /// Each marker's position in the body frame (mm), in `markers` order.
    #[serde(default)]
    pub local_mm: Vec<[f64; 3]>,
}

impl MarkerSet {
    /// Reads a marker set file.
    pub fn load(path: &std::path::Path) -> Result<Self, ImportError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ImportError::io(&name, &e))?;
        Self::parse(&name, &text)
    }

    pub fn parse(name: &str, text: &str) -> Result<Self, ImportError> {
        toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map(|s| line_column(text, s.start)).unwrap_or((1, 1));
            ImportError::line(name, line, Some(column), e.message().to_string())
        })
    }

    /// The set as TOML, as `mpf inspect --propose-markers` writes it.
    pub fn to_toml(&self) -> String {
        let mut out = format!("max_residual_mm = {}\n", self.max_residual_mm);
        for (body, spec) in &self.body {
            out.push_str(&format!("\n[body.{}]\nmarkers = [", toml_key(body)));
            let names: Vec<String> = spec.markers.iter().map(|m| format!("{m:?}")).collect();
            out.push_str(&names.join(", "));
            out.push_str("]\n");
            if !spec.local_mm.is_empty() {
                let local: Vec<String> =
                    spec.local_mm.iter().map(|p| format!("[{:.2}, {:.2}, {:.2}]", p[0], p[1], p[2])).collect();
                out.push_str(&format!("local_mm = [{}]\n", local.join(", ")));
            }
        }
        out
    }
}

fn toml_key(name: &str) -> String {
    if !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        name.to_string()
    } else {
        format!("{name:?}")
    }
}

fn line_column(text: &str, offset: usize) -> (u64, u64) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() as u64 + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) as u64 + 1;
    (line, column)
}

/// The rotation and translation that best map `from` onto `to` (least squares), and the RMS
/// distance left.
pub fn kabsch(from: &[Point3<f64>], to: &[Point3<f64>]) -> Option<(Rotation3<f64>, Vector3<f64>, f64)> {
    if from.len() < 3 || from.len() != to.len() {
        return None;
    }
    let n = from.len() as f64;
    let cf = from.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let ct = to.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut h = Matrix3::zeros();
    for (f, t) in from.iter().zip(to) {
        h += (f.coords - cf) * (t.coords - ct).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (v_t.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0; // a reflection is not a pose
    }
    let rotation = Rotation3::from_matrix_unchecked(v_t.transpose() * d * u.transpose());
    let translation = ct - rotation * cf;
    let rms =
        (from.iter().zip(to).map(|(f, t)| (rotation * f.coords + translation - t.coords).norm_squared()).sum::<f64>()
            / n)
            .sqrt();
    rms.is_finite().then_some((rotation, translation, rms))
}

/// One body of a marker set, resolved against a take's markers.
#[derive(Debug, Clone)]
struct SolvedBody {
    name: String,
    /// The take's marker index of each of the body's markers.
    columns: Vec<usize>,
    /// The markers in the body frame (m); empty until learned from a complete frame.
    template: Vec<Point3<f64>>,
}

/// What solving found, per body.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SolveReport {
    /// Frames each body was untracked in (too few markers, or too large a residual).
    pub untracked: BTreeMap<String, usize>,
    /// The largest RMS residual of a tracked frame (m).
    pub worst_residual_m: BTreeMap<String, f64>,
    /// Each marker name or glob of the set, and the take's marker it chose.
    pub chosen: Vec<(String, String)>,
}

/// Solves a marker set's bodies frame by frame.
#[derive(Debug, Clone)]
pub struct BodySolver {
    bodies: Vec<SolvedBody>,
    max_residual_m: f64,
    pub report: SolveReport,
}

impl BodySolver {
    /// Resolves `set`'s marker names and globs against the take's `markers`; `file` names the
    /// take in errors. A name that matches no marker, or a glob that matches several, is refused
    /// with the candidates.
    pub fn resolve(set: &MarkerSet, markers: &[String], file: &str) -> Result<Self, ImportError> {
        let mut bodies = Vec::new();
        let mut chosen = Vec::new();
        for (body, spec) in &set.body {
            let mut columns = Vec::new();
            for pattern in &spec.markers {
                let column = choose_marker(pattern, markers)
                    .map_err(|m| ImportError::file(file, format!("the marker set's body `{body}`: {m}")))?;
                if columns.contains(&column) {
                    return Err(ImportError::file(
                        file,
                        format!("the marker set's body `{body}` names marker `{}` twice", markers[column]),
                    ));
                }
                chosen.push((pattern.clone(), markers[column].clone()));
                columns.push(column);
            }
            if columns.len() < 3 {
                return Err(ImportError::file(
                    file,
                    format!("the marker set's body `{body}` has {} markers; a pose needs at least 3", columns.len()),
                ));
            }
            if !spec.local_mm.is_empty() && spec.local_mm.len() != columns.len() {
                return Err(ImportError::file(
                    file,
                    format!(
                        "the marker set's body `{body}`: {} `local_mm` positions for {} markers",
                        spec.local_mm.len(),
                        columns.len()
                    ),
                ));
            }
            let template = spec.local_mm.iter().map(|p| Point3::from(Vector3::from(*p) * 0.001)).collect();
            bodies.push(SolvedBody { name: body.clone(), columns, template });
        }
        let max_residual_m = set.max_residual_mm * 0.001;
        Ok(Self { bodies, max_residual_m, report: SolveReport { chosen, ..Default::default() } })
    }

    /// The bodies' names, in the order [`BodySolver::solve`] gives them.
    pub fn names(&self) -> Vec<String> {
        self.bodies.iter().map(|b| b.name.clone()).collect()
    }

    /// The bodies whose template is still to be learned from a frame that sees all their markers.
    pub fn missing_templates(&self) -> Vec<String> {
        self.bodies.iter().filter(|b| b.template.is_empty()).map(|b| b.name.clone()).collect()
    }

    /// Learns the template of every body still without one that `markers` sees whole.
    pub fn learn_templates(&mut self, markers: &[Option<[f64; 3]>]) {
        for body in self.bodies.iter_mut().filter(|b| b.template.is_empty()) {
            let seen: Option<Vec<Vector3<f64>>> =
                body.columns.iter().map(|&c| markers.get(c).copied().flatten().map(Vector3::from)).collect();
            if let Some(seen) = seen {
                let centroid = seen.iter().fold(Vector3::zeros(), |a, p| a + p) / seen.len() as f64;
                body.template = seen.iter().map(|p| Point3::from(p - centroid)).collect();
            }
        }
    }

    /// Every body's pose in this frame of markers (metres, Z-up), `None` where untracked.
    pub fn solve(&mut self, markers: &[Option<[f64; 3]>]) -> Vec<Option<BodySample>> {
        let mut out = Vec::with_capacity(self.bodies.len());
        for body in &self.bodies {
            let (from, to): (Vec<Point3<f64>>, Vec<Point3<f64>>) = body
                .columns
                .iter()
                .zip(&body.template)
                .filter_map(|(&c, local)| markers.get(c).copied().flatten().map(|p| (*local, Point3::from(p))))
                .unzip();
            match kabsch(&from, &to).filter(|(_, _, rms)| *rms <= self.max_residual_m) {
                Some((rotation, translation, rms)) => {
                    let q = UnitQuaternion::from_rotation_matrix(&rotation);
                    let worst = self.report.worst_residual_m.entry(body.name.clone()).or_insert(0.0);
                    *worst = worst.max(rms);
                    out.push(Some(BodySample {
                        pose: Pose { translation: translation.into(), rotation_xyzw: [q.i, q.j, q.k, q.w] },
                        mean_error_m: rms as f32,
                    }));
                }
                None => {
                    *self.report.untracked.entry(body.name.clone()).or_insert(0) += 1;
                    out.push(None);
                }
            }
        }
        out
    }
}

/// The one marker `pattern` names: itself, or the one marker its glob matches.
fn choose_marker(pattern: &str, markers: &[String]) -> Result<usize, String> {
    let exact: Vec<usize> = (0..markers.len()).filter(|&i| markers[i] == pattern).collect();
    match exact.as_slice() {
        [one] => return Ok(*one),
        [] => {}
        // Two columns of one name: either could be the body's; choosing one would be a guess.
        several => {
            return Err(format!(
                "the take has {} markers named `{pattern}` (marker columns {}); rename them in the export",
                several.len(),
                several.iter().map(|i| (i + 1).to_string()).collect::<Vec<_>>().join(", ")
            ))
        }
    }
    let glob = wildmatch::WildMatch::new(pattern);
    let matches: Vec<usize> = (0..markers.len()).filter(|&i| glob.matches(&markers[i])).collect();
    match matches.as_slice() {
        [one] => Ok(*one),
        [] => Err(format!(
            "`{pattern}` matches no marker of the take (its markers: {})",
            if markers.is_empty() { "none".to_string() } else { markers.join(", ") }
        )),
        several => Err(format!(
            "`{pattern}` matches {} markers ({}); make it match one",
            several.len(),
            several.iter().map(|&i| markers[i].as_str()).collect::<Vec<_>>().join(", ")
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_two_markers_of_the_take_share_is_refused_not_guessed() {
        // Found by the QTM TSV fuzz target: a header naming `hand:M2` twice.
        let markers: Vec<String> = ["hand:M1", "hand:M2", "hand:M2", "hand:M3"].map(String::from).to_vec();
        let err = choose_marker("hand:M2", &markers).unwrap_err();
        assert!(err.contains("2 markers named `hand:M2`") && err.contains("columns 2, 3"), "{err}");
        assert_eq!(choose_marker("hand:M3", &markers), Ok(3));
    }

    #[test]
    fn kabsch_recovers_a_pose_and_refuses_too_few_markers() {
        let local = [
            Point3::new(0.03, 0.0, 0.0),
            Point3::new(0.0, 0.04, 0.0),
            Point3::new(0.0, 0.0, 0.05),
            Point3::new(-0.02, -0.02, 0.01),
        ];
        let rotation = Rotation3::from_euler_angles(0.4, -0.7, 2.0);
        let translation = Vector3::new(0.5, -0.2, 0.9);
        let seen: Vec<Point3<f64>> = local.iter().map(|p| Point3::from(rotation * p.coords + translation)).collect();
        let (r, t, rms) = kabsch(&local, &seen).unwrap();
        let off = |r: &Rotation3<f64>| (r.matrix() - rotation.matrix()).norm();
        assert!(off(&r) < 1e-9 && (t - translation).norm() < 1e-9 && rms < 1e-9);
        let (r, _, _) = kabsch(&local[..3], &seen[..3]).unwrap();
        assert!(off(&r) < 1e-9);
        assert!(kabsch(&local[..2], &seen[..2]).is_none());
    }

    #[test]
    fn globs_choose_one_marker_each_and_say_why_when_they_cannot() {
        let markers: Vec<String> =
            ["S1:STYLR", "S1:STYLU", "S1:HAND", "S1:BOX1", "S1:BOX2", "S1:BOX3"].map(String::from).to_vec();
        let set = MarkerSet::parse(
            "set.toml",
            "[body.hand]\nmarkers = [\"*:STYLR\", \"*:STYLU\", \"*:HAND\"]\n[body.box]\nmarkers = [\"*BOX1\", \"*BOX2\", \"S1:BOX3\"]\n",
        )
        .unwrap();
        let solver = BodySolver::resolve(&set, &markers, "take.c3d").unwrap();
        assert_eq!(solver.names(), ["box", "hand"]);
        assert!(solver.report.chosen.contains(&("*:STYLU".to_string(), "S1:STYLU".to_string())));
        let ambiguous = MarkerSet::parse("set.toml", "[body.hand]\nmarkers = [\"S1:STYL*\", \"a\", \"b\"]\n").unwrap();
        let error = BodySolver::resolve(&ambiguous, &markers, "take.c3d").unwrap_err().to_string();
        assert!(error.contains("`S1:STYL*` matches 2 markers (S1:STYLR, S1:STYLU)"), "{error}");
        let missing = MarkerSet::parse("set.toml", "[body.hand]\nmarkers = [\"S2:*\", \"a\", \"b\"]\n").unwrap();
        let error = BodySolver::resolve(&missing, &markers, "take.c3d").unwrap_err().to_string();
        assert!(error.starts_with("take.c3d: the marker set's body `hand`: `S2:*` matches no marker"), "{error}");
        let error = MarkerSet::parse("set.toml", "[body.hand]\nmarker = []\n").unwrap_err().to_string();
        assert!(error.starts_with("set.toml:2:1: unknown field `marker`"), "{error}");
    }

    #[test]
    fn a_proposed_set_reads_back_as_itself() {
        let set = MarkerSet {
            body: BTreeMap::from([(
                "Right Hand".to_string(),
                BodyMarkers { markers: vec!["a".into(), "b:c".into(), "d".into()], local_mm: vec![[1.0, 2.0, 3.0]; 3] },
            )]),
            max_residual_mm: 4.0,
        };
        assert_eq!(MarkerSet::parse("p.toml", &set.to_toml()).unwrap(), set);
    }
}
