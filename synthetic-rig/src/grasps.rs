//! Wrist grasp poses: 100 distinct ones per (object, pre-shape) pair, in the object frame.
//!
//! Hand frame (the wrist rigid body): `x` = approach axis (the palm's normal, pointing into
//! the object), `z` = the fingers' direction, `y = z × x` (the thumb side). Each pre-shape on
//! each primitive has an approach family — side wraps all round the vertical axis, top grasps
//! with any roll about it, rim and edge grasps, handle grasps around the handle — and the 100
//! grasps of a pair are spread over that family's parameters by a Halton sequence, with about
//! +-15 degrees of roll jitter about the approach axis.

use crate::random::{halton, Rng};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use object_catalogue::{Catalogue, Object, Shape};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Wrist-to-palm-centre distance plus palm thickness: how far the wrist stays off the surface.
const POWER_STANDOFF: f64 = 0.075;
/// Precision grasps hold the object at the fingertips: the wrist stays further back.
const PRECISION_STANDOFF: f64 = 0.095;
/// Widest span a power wrap closes around.
const HAND_SPAN: f64 = 0.11;
/// Roll jitter about the approach axis.
const ROLL_JITTER: f64 = 15.0 * PI / 180.0;

/// One grasp of one pair.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasp {
    /// Index within its pair (0..100).
    pub id: u32,
    pub object_id: u32,
    pub preshape: u32,
    /// The wrist pose in the object frame at contact.
    pub pose: Isometry3<f64>,
}

impl Grasp {
    /// The approach axis (the hand frame's x) in the object frame.
    pub fn approach(&self) -> Vector3<f64> {
        self.pose.rotation * Vector3::x()
    }
}

/// The approach families.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Family {
    /// Horizontal approach all round a standing body; `avoid_handle` keeps off the +x sector.
    SideWrap { avoid_handle: bool },
    /// From above, tilted up to `max_tilt`; `align` fixes the thumb across the thinnest
    /// horizontal dimension, otherwise any roll about the vertical.
    Top { max_tilt: f64, align: bool, offset: f64 },
    /// At the top rim, from outside and above.
    Rim,
    /// At the handle on +x, from outside.
    Handle,
    /// Horizontal at an edge, thumb vertical.
    Lateral,
    /// Lying cylinder, from above; `at_end` grasps near an end instead of the middle.
    LyingTop { at_end: bool },
}

fn family(object: &Object, preshape: &str) -> Family {
    let long_box = matches!(object.shape, Shape::Box { x, y, .. } if x.max(y) > 0.15);
    match (preshape, object.shape) {
        ("power", Shape::Box { .. }) if object.handle && long_box => Family::Handle,
        ("power", Shape::Cylinder { .. } | Shape::Box { .. }) => Family::SideWrap { avoid_handle: object.handle },
        ("power", Shape::Lying { .. }) => Family::LyingTop { at_end: false },
        ("power", Shape::Flat { .. }) => Family::Top { max_tilt: 25f64.to_radians(), align: true, offset: 0.3 },
        ("spherical", _) => Family::Top { max_tilt: 20f64.to_radians(), align: false, offset: 0.15 },
        ("tripod", Shape::Lying { .. }) | ("pinch", Shape::Lying { .. }) => Family::LyingTop { at_end: true },
        ("tripod", Shape::Box { .. } | Shape::Flat { .. }) => {
            Family::Top { max_tilt: 40f64.to_radians(), align: true, offset: 0.35 }
        }
        ("tripod", _) => Family::Top { max_tilt: 40f64.to_radians(), align: false, offset: 0.3 },
        ("pinch", Shape::Cylinder { .. } | Shape::Bowl { .. }) => Family::Rim,
        ("pinch", _) => Family::Top { max_tilt: 30f64.to_radians(), align: true, offset: 0.35 },
        ("hook", _) => Family::Handle,
        ("lateral", _) => Family::Lateral,
        (_, _) => Family::SideWrap { avoid_handle: object.handle },
    }
}

fn is_precision(preshape: &str) -> bool {
    matches!(preshape, "tripod" | "pinch" | "lateral")
}

/// A wrist pose from its approach axis, a hint of the fingers' direction and the contact point.
fn wrist_pose(
    approach: Vector3<f64>,
    fingers_hint: Vector3<f64>,
    contact: Vector3<f64>,
    standoff: f64,
    roll: f64,
) -> Isometry3<f64> {
    let x = approach.normalize();
    let mut z = fingers_hint - x * fingers_hint.dot(&x);
    if z.norm() < 1e-6 {
        z = x.cross(&Vector3::z()).cross(&x);
        if z.norm() < 1e-6 {
            z = x.cross(&Vector3::y());
        }
    }
    let z = z.normalize();
    let y = z.cross(&x);
    let base = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    let rolled = base * Rotation3::from_axis_angle(&Vector3::x_axis(), roll);
    let position = contact - x * standoff;
    Isometry3::from_parts(Translation3::from(position), UnitQuaternion::from_rotation_matrix(&rolled))
}

fn horizontal(angle: f64) -> Vector3<f64> {
    Vector3::new(angle.cos(), angle.sin(), 0.0)
}

/// Radius of the object's footprint boundary in direction `angle` (ellipse through the box's
/// half extents, exact for cylinders).
fn footprint_radius(shape: &Shape, angle: f64) -> f64 {
    let [hx, hy, _] = shape.half_extents();
    let (c, s) = (angle.cos(), angle.sin());
    match shape {
        Shape::Box { .. } | Shape::Flat { .. } => (hx / c.abs().max(1e-9)).min(hy / s.abs().max(1e-9)),
        _ => 1.0 / ((c / hx).powi(2) + (s / hy).powi(2)).sqrt(),
    }
}

/// The 100 (or `count`) grasps of one pair, reproducible from `seed`.
pub fn generate_grasps(object: &Object, preshape: u32, catalogue: &Catalogue, count: usize, seed: u64) -> Vec<Grasp> {
    let name = catalogue.preshape_name(preshape);
    let family = family(object, name);
    let standoff = if is_precision(name) { PRECISION_STANDOFF } else { POWER_STANDOFF };
    let mut rng = Rng::derive(seed, "grasps", (object.id as u64) << 8 | preshape as u64);
    let phase = (rng.unit(), rng.unit(), rng.unit());
    (0..count)
        .map(|i| {
            let u = [
                (halton(i as u64, 2) + phase.0) % 1.0,
                (halton(i as u64, 3) + phase.1) % 1.0,
                (halton(i as u64, 5) + phase.2) % 1.0,
            ];
            let draw = Draw { u, standoff, roll: rng.uniform(-ROLL_JITTER, ROLL_JITTER) };
            let pose = match family {
                Family::SideWrap { avoid_handle } => draw.side_wrap(object.shape, avoid_handle),
                Family::Top { max_tilt, align, offset } => draw.top(object.shape, max_tilt, align, offset),
                Family::Rim => draw.rim(object),
                Family::Handle => draw.handle(object.shape),
                Family::Lateral => draw.lateral(object.shape),
                Family::LyingTop { at_end } => draw.lying_top(object.shape, at_end),
            };
            Grasp { id: i as u32, object_id: object.id, preshape, pose }
        })
        .collect()
}

/// One grasp's draw: three quasi-random parameters in [0, 1), the standoff and the roll
/// jitter; each family turns them into a wrist pose.
struct Draw {
    u: [f64; 3],
    standoff: f64,
    roll: f64,
}

impl Draw {
    fn pose(&self, approach: Vector3<f64>, fingers_hint: Vector3<f64>, contact: Vector3<f64>) -> Isometry3<f64> {
        wrist_pose(approach, fingers_hint, contact, self.standoff, self.roll)
    }

    /// Fingers along the horizontal tangent at `azimuth`.
    fn tangent(azimuth: f64) -> Vector3<f64> {
        Vector3::new(-azimuth.sin(), azimuth.cos(), 0.0)
    }

    fn side_wrap(&self, shape: Shape, avoid_handle: bool) -> Isometry3<f64> {
        let u = self.u;
        let azimuth = match shape {
            Shape::Box { x, y, .. } => {
                // Approach a face whose width across the palm fits the hand.
                let mut faces: Vec<f64> = Vec::new();
                if x <= HAND_SPAN {
                    faces.extend([FRAC_PI_2, -FRAC_PI_2]);
                }
                if y <= HAND_SPAN {
                    faces.extend([0.0, PI]);
                }
                if faces.is_empty() {
                    faces.extend([FRAC_PI_2, -FRAC_PI_2]);
                }
                if avoid_handle {
                    faces.retain(|f| f.cos() < 0.5);
                }
                let face = faces[((u[0] * faces.len() as f64) as usize).min(faces.len() - 1)];
                face + ((u[0] * faces.len() as f64).fract() - 0.5) * 50f64.to_radians()
            }
            _ if avoid_handle => 45f64.to_radians() + u[0] * 270f64.to_radians(),
            _ => u[0] * TAU,
        };
        let out = horizontal(azimuth);
        let contact = out * footprint_radius(&shape, azimuth) + Vector3::z() * shape.height() * (0.3 + 0.4 * u[1]);
        self.pose(-out, Self::tangent(azimuth), contact)
    }

    fn top(&self, shape: Shape, max_tilt: f64, align: bool, offset: f64) -> Isometry3<f64> {
        let u = self.u;
        let [hx, hy, _] = shape.half_extents();
        let tilt = max_tilt * u[1];
        let tilt_dir = u[2] * TAU;
        let approach = (-Vector3::z() * tilt.cos() + horizontal(tilt_dir) * tilt.sin()).normalize();
        let roll_about_vertical = if align {
            // Thumb across the thinnest horizontal dimension, either way round.
            let across = if hx <= hy { 0.0 } else { FRAC_PI_2 };
            across + if u[0] < 0.5 { 0.0 } else { PI } + (u[0] * 2.0).fract() * 0.3 - 0.15
        } else {
            u[0] * TAU
        };
        let long_axis = if hx >= hy { Vector3::x() * hx } else { Vector3::y() * hy };
        let along = (u[2] * 2.0 - 1.0) * offset;
        let contact = Vector3::z() * shape.height() + long_axis * along * if align { 1.0 } else { 0.3 };
        self.pose(approach, horizontal(roll_about_vertical + FRAC_PI_2), contact)
    }

    fn rim(&self, object: &Object) -> Isometry3<f64> {
        let u = self.u;
        let azimuth = if object.handle { 45f64.to_radians() + u[0] * 270f64.to_radians() } else { u[0] * TAU };
        let elevation = (30.0 + 40.0 * u[1]).to_radians();
        let out = horizontal(azimuth);
        let approach = -out * elevation.cos() - Vector3::z() * elevation.sin();
        let contact = out * footprint_radius(&object.shape, azimuth) + Vector3::z() * object.shape.height();
        self.pose(approach, Self::tangent(azimuth), contact)
    }

    fn handle(&self, shape: Shape) -> Isometry3<f64> {
        let [hx, _, _] = shape.half_extents();
        let azimuth = (self.u[0] - 0.5) * 90f64.to_radians();
        let out = horizontal(azimuth);
        let handle_centre = Vector3::new(hx + 0.025, 0.0, shape.height() * (0.35 + 0.4 * self.u[1]));
        self.pose(-out, -Vector3::z(), handle_centre + out * 0.015)
    }

    fn lateral(&self, shape: Shape) -> Isometry3<f64> {
        let u = self.u;
        let [hx, hy, _] = shape.half_extents();
        let azimuth = match shape {
            Shape::Box { .. } | Shape::Flat { .. } => {
                // The thin edges: approach along the longer horizontal axis.
                let base = if hx >= hy { 0.0 } else { FRAC_PI_2 };
                base + if u[0] < 0.5 { 0.0 } else { PI } + ((u[0] * 2.0).fract() - 0.5) * 60f64.to_radians()
            }
            _ => u[0] * TAU,
        };
        let out = horizontal(azimuth);
        let z = match shape {
            Shape::Bowl { .. } => shape.height() * 0.9,
            _ => shape.height() * (0.4 + 0.3 * u[1]),
        };
        let contact = out * footprint_radius(&shape, azimuth) + Vector3::z() * z;
        // Thumb on top: fingers point along the edge's tangent.
        let sign = if u[2] < 0.5 { 1.0 } else { -1.0 };
        self.pose(-out, Self::tangent(azimuth) * sign, contact)
    }

    /// A lying cylinder from above (`family` gives this family to lying shapes only; another
    /// shape is treated as a lying cylinder of its height and width).
    fn lying_top(&self, shape: Shape, at_end: bool) -> Isometry3<f64> {
        let u = self.u;
        let (length, diameter) = match shape {
            Shape::Lying { length, diameter } => (length, diameter),
            other => (2.0 * other.half_extents()[0], other.height()),
        };
        let along = if at_end {
            (if u[0] < 0.5 { -1.0 } else { 1.0 }) * (0.25 + 0.2 * (u[0] * 2.0).fract())
        } else {
            (u[0] - 0.5) * 0.6
        };
        let tilt = (if at_end { 35.0 } else { 25.0 } * u[1]).to_radians();
        let tilt_dir = u[2] * TAU;
        let approach = (-Vector3::z() * tilt.cos() + horizontal(tilt_dir) * tilt.sin()).normalize();
        let across = FRAC_PI_2 + if u[2] < 0.5 { 0.0 } else { PI } + (u[1] - 0.5) * 0.4;
        let contact = Vector3::new(along * length, 0.0, diameter);
        self.pose(approach, horizontal(across + FRAC_PI_2), contact)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_pair_gets_100_distinct_grasps_outside_the_object() {
        let catalogue = Catalogue::ycb();
        for object in &catalogue.objects {
            for &preshape in &object.preshapes {
                let grasps = generate_grasps(object, preshape, &catalogue, 100, 1);
                assert_eq!(grasps.len(), 100);
                for (i, a) in grasps.iter().enumerate() {
                    assert!(a.pose.translation.vector.iter().all(|v| v.is_finite()));
                    assert!((a.pose.rotation.norm() - 1.0).abs() < 1e-9);
                    // The wrist is never inside the object's bounding cylinder.
                    let [hx, hy, _] = object.shape.half_extents();
                    let t = a.pose.translation.vector;
                    let inside =
                        t.x.abs() < hx * 0.9 && t.y.abs() < hy * 0.9 && t.z > 0.0 && t.z < object.shape.height() * 0.9;
                    assert!(
                        !inside,
                        "{} {}: grasp {i} inside the object at {t:?}",
                        object.name,
                        catalogue.preshape_name(preshape)
                    );
                    for b in &grasps[i + 1..] {
                        let dt = (a.pose.translation.vector - b.pose.translation.vector).norm();
                        let dr = a.pose.rotation.angle_to(&b.pose.rotation);
                        assert!(dt > 1e-4 || dr > 1e-3, "{} has duplicate grasps", object.name);
                    }
                }
            }
        }
    }

    #[test]
    fn reproducible_from_the_seed() {
        let catalogue = Catalogue::ycb();
        let mug = catalogue.object("mug").unwrap();
        let a = generate_grasps(mug, mug.preshapes[0], &catalogue, 100, 42);
        let b = generate_grasps(mug, mug.preshapes[0], &catalogue, 100, 42);
        let c = generate_grasps(mug, mug.preshapes[0], &catalogue, 100, 43);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn side_wraps_cover_all_round_and_top_grasps_point_down() {
        let catalogue = Catalogue::ycb();
        let can = catalogue.object("master_chef_can").unwrap();
        let power = generate_grasps(can, can.preshapes[0], &catalogue, 100, 3);
        let mut octants = [0; 8];
        for g in &power {
            let a = g.approach();
            assert!(a.z.abs() < 1e-9, "side wraps are horizontal");
            let azimuth = (-a.y).atan2(-a.x).rem_euclid(TAU);
            octants[((azimuth / TAU * 8.0) as usize).min(7)] += 1;
        }
        assert!(octants.iter().all(|&n| n >= 8), "all round: {octants:?}");
        let spherical = generate_grasps(can, can.preshapes[1], &catalogue, 100, 3);
        assert!(spherical.iter().all(|g| g.approach().z < -0.9));
    }
}
