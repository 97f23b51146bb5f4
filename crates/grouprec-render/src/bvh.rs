//! Biovision Hierarchy (`.bvh`) motion of one skeleton: the joint tree with rest offsets, then
//! one line per frame with the root's position and every joint's rotation as Euler angles in
//! degrees, channel order `Zrotation Xrotation Yrotation` (the rotation matrix is
//! `Rz · Rx · Ry`), the order most BVH tools (Blender among them) write and read. Joints
//! without children end in an `End Site`. Units are the caller's (metres here); the numbers are
//! written as given, so a caller wanting y-up turns its data first.

use std::fmt::Write as _;

use crate::Error;

/// One skeleton's motion for [`write_bvh`].
#[derive(Debug, Clone)]
pub struct BvhMotion<'a> {
    /// Joint names (no whitespace).
    pub joint_names: &'a [&'a str],
    /// Parent of each joint; exactly one root (`None`), parents before children.
    pub parents: &'a [Option<usize>],
    /// Each joint's rest offset from its parent (the root's: its rest position).
    pub offsets: &'a [[f32; 3]],
    /// Seconds per frame.
    pub frame_time: f64,
    /// Per frame, the root's position.
    pub root_positions: &'a [[f32; 3]],
    /// Per frame, per joint, its rotation relative to its parent, unit quaternion `[x, y, z, w]`.
    pub rotations: &'a [Vec<[f32; 4]>],
}

fn invalid(why: String) -> Error {
    Error::Invalid { what: "BVH motion", why }
}

/// A unit quaternion `[x, y, z, w]` as `Rz · Rx · Ry` Euler angles `(z, x, y)` in degrees.
pub fn quaternion_to_zxy_degrees(q: [f32; 4]) -> [f64; 3] {
    let [x, y, z, w] = q.map(f64::from);
    let n = (x * x + y * y + z * z + w * w).sqrt();
    let (x, y, z, w) = (x / n, y / n, z / n, w / n);
    // Rotation matrix entries used by the Z-X-Y decomposition.
    let r01 = 2.0 * (x * y - w * z);
    let r11 = 1.0 - 2.0 * (x * x + z * z);
    let r21 = 2.0 * (y * z + w * x);
    let r20 = 2.0 * (x * z - w * y);
    let r22 = 1.0 - 2.0 * (x * x + y * y);
    let bx = r21.clamp(-1.0, 1.0).asin();
    let az = (-r01).atan2(r11);
    let cy = (-r20).atan2(r22);
    [az.to_degrees(), bx.to_degrees(), cy.to_degrees()]
}

/// The `.bvh` text of `motion`. Errors on an inconsistent tree or sample counts.
pub fn write_bvh(motion: &BvhMotion<'_>) -> Result<String, Error> {
    let j = motion.joint_names.len();
    if j == 0 || motion.parents.len() != j || motion.offsets.len() != j {
        return Err(invalid(format!(
            "{j} names, {} parents, {} offsets",
            motion.parents.len(),
            motion.offsets.len()
        )));
    }
    let roots: Vec<usize> = (0..j).filter(|&k| motion.parents[k].is_none()).collect();
    if roots.len() != 1 || motion.parents.iter().enumerate().any(|(k, p)| p.is_some_and(|p| p >= k))
    {
        return Err(invalid("one root, and every parent before its child".into()));
    }
    if motion.joint_names.iter().any(|n| n.is_empty() || n.contains(char::is_whitespace)) {
        return Err(invalid("joint names must be non-empty words".into()));
    }
    let frames = motion.rotations.len();
    if motion.root_positions.len() != frames || motion.rotations.iter().any(|r| r.len() != j) {
        return Err(invalid("one root position and one rotation per joint per frame".into()));
    }
    if !(motion.frame_time.is_finite() && motion.frame_time > 0.0) {
        return Err(invalid(format!("frame time {}", motion.frame_time)));
    }
    let children = |k: usize| (0..j).filter(move |&m| motion.parents[m] == Some(k));
    let mut out = String::from("HIERARCHY\n");
    // Depth-first: the order joints appear is the order of their channels in MOTION.
    let mut order = Vec::with_capacity(j);
    fn emit(
        k: usize,
        depth: usize,
        motion: &BvhMotion<'_>,
        children: &dyn Fn(usize) -> Vec<usize>,
        out: &mut String,
        order: &mut Vec<usize>,
    ) {
        let pad = "  ".repeat(depth);
        let [x, y, z] = motion.offsets[k];
        let kind = if depth == 0 { "ROOT" } else { "JOINT" };
        let _ = writeln!(out, "{pad}{kind} {}\n{pad}{{", motion.joint_names[k]);
        let _ = writeln!(out, "{pad}  OFFSET {x:.6} {y:.6} {z:.6}");
        if depth == 0 {
            let _ = writeln!(
                out,
                "{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            );
        } else {
            let _ = writeln!(out, "{pad}  CHANNELS 3 Zrotation Xrotation Yrotation");
        }
        order.push(k);
        let kids = children(k);
        if kids.is_empty() {
            let _ = writeln!(out, "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 0 0\n{pad}  }}");
        }
        for c in kids {
            emit(c, depth + 1, motion, children, out, order);
        }
        let _ = writeln!(out, "{pad}}}");
    }
    let kids = |k: usize| children(k).collect::<Vec<_>>();
    emit(roots[0], 0, motion, &kids, &mut out, &mut order);
    let _ = writeln!(out, "MOTION\nFrames: {frames}\nFrame Time: {:.8}", motion.frame_time);
    for f in 0..frames {
        let [x, y, z] = motion.root_positions[f];
        let mut line = format!("{x:.6} {y:.6} {z:.6}");
        for &k in &order {
            let [a, b, c] = quaternion_to_zxy_degrees(motion.rotations[f][k]);
            let _ = write!(line, " {a:.4} {b:.4} {c:.4}");
        }
        out.push_str(&line);
        out.push('\n');
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    /// `Rz(a) · Rx(b) · Ry(c)` as a quaternion `[x, y, z, w]` (angles in degrees).
    fn zxy(a: f64, b: f64, c: f64) -> [f64; 4] {
        let mul = |p: [f64; 4], q: [f64; 4]| {
            let ([px, py, pz, pw], [qx, qy, qz, qw]) = (p, q);
            [
                pw * qx + px * qw + py * qz - pz * qy,
                pw * qy - px * qz + py * qw + pz * qx,
                pw * qz + px * qy - py * qx + pz * qw,
                pw * qw - px * qx - py * qy - pz * qz,
            ]
        };
        let axis = |k: usize, deg: f64| {
            let h = deg.to_radians() / 2.0;
            let mut q = [0.0, 0.0, 0.0, h.cos()];
            q[k] = h.sin();
            q
        };
        mul(mul(axis(2, a), axis(0, b)), axis(1, c))
    }

    #[test]
    fn euler_angles_round_trip_through_the_zxy_order() {
        for (a, b, c) in [(10.0, 20.0, 30.0), (-120.0, 45.0, 170.0), (0.0, -80.0, -5.0)] {
            let q = zxy(a, b, c).map(|v| v as f32);
            let [ra, rb, rc] = quaternion_to_zxy_degrees(q);
            assert!((ra - a).abs() < 1e-3 && (rb - b).abs() < 1e-3 && (rc - c).abs() < 1e-3);
        }
    }

    #[test]
    fn a_two_joint_chain_is_written_depth_first_with_its_motion() {
        let names = ["hips", "knee", "toe"];
        let parents = [None, Some(0), Some(0)];
        let offsets = [[0.0, 1.0, 0.0], [0.1, -0.5, 0.0], [-0.1, -0.5, 0.0]];
        let rot = vec![zxy(30.0, 0.0, 0.0).map(|v| v as f32); 3];
        let motion = BvhMotion {
            joint_names: &names,
            parents: &parents,
            offsets: &offsets,
            frame_time: 1.0 / 30.0,
            root_positions: &[[0.0, 1.0, 0.0], [0.1, 1.0, 0.0]],
            rotations: &[rot.clone(), rot],
        };
        let text = write_bvh(&motion).unwrap();
        assert!(text.starts_with("HIERARCHY\nROOT hips\n{\n  OFFSET 0.000000 1.000000 0.000000"));
        assert!(text.contains("  JOINT knee\n") && text.contains("End Site"));
        assert!(text.contains("MOTION\nFrames: 2\nFrame Time: 0.03333333\n"));
        let last = text.lines().last().unwrap();
        let values: Vec<f64> = last.split(' ').map(|v| v.parse().unwrap()).collect();
        assert_eq!(values.len(), 6 + 3 + 3);
        assert!((values[0] - 0.1).abs() < 1e-9 && (values[3] - 30.0).abs() < 1e-3);
        let bad = BvhMotion { parents: &[None, None, Some(0)], ..motion.clone() };
        assert!(write_bvh(&bad).unwrap_err().to_string().contains("one root"));
    }
}
