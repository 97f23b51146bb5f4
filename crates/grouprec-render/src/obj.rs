//! Wavefront OBJ text, as the official demo writes it (`v` lines, then 1-based `f` lines).

use std::fmt::Write;

use crate::Error;
use crate::scene::check_mesh;

/// One mesh as OBJ text: a `v x y z` line per vertex (6 decimals, coordinates unchanged, i.e.
/// camera space for the demo's meshes), then an `f a b c` line per face with **1-based**
/// indices. Errors on a face index out of range or a non-finite vertex.
pub fn write_obj(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Result<String, Error> {
    check_mesh(0, vertices, faces)?;
    // "-12.345678 " is ~11 bytes a coordinate; a face line ~20.
    let mut out = String::with_capacity(vertices.len() * 36 + faces.len() * 20);
    for [x, y, z] in vertices {
        writeln!(out, "v {x:.6} {y:.6} {z:.6}").expect("writing to a String cannot fail");
    }
    for [a, b, c] in faces {
        let [a, b, c] = [a, b, c].map(|&i| u64::from(i) + 1);
        writeln!(out, "f {a} {b} {c}").expect("writing to a String cannot fail");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_meshes::octahedron_at;

    /// A minimal reader, independent of the writer: `v` and `f` lines only.
    fn parse(text: &str) -> (Vec<[f64; 3]>, Vec<[u64; 3]>) {
        let (mut v, mut f) = (Vec::new(), Vec::new());
        for line in text.lines() {
            let mut it = line.split_whitespace();
            match it.next() {
                Some("v") => {
                    let xs: Vec<f64> = it.map(|t| t.parse().expect("a number")).collect();
                    v.push([xs[0], xs[1], xs[2]]);
                }
                Some("f") => {
                    let xs: Vec<u64> = it.map(|t| t.parse().expect("an index")).collect();
                    f.push([xs[0], xs[1], xs[2]]);
                }
                other => panic!("unexpected line {other:?}"),
            }
        }
        (v, f)
    }

    #[test]
    fn obj_round_trips_with_one_based_faces() {
        let (v, f) = octahedron_at([0.3, -0.2, 5.0], 0.123_456_7);
        let text = write_obj(&v, &f).expect("valid mesh");
        let (pv, pf) = parse(&text);
        assert_eq!((pv.len(), pf.len()), (6, 8));
        for (p, q) in pv.iter().zip(&v) {
            for k in 0..3 {
                assert!((p[k] - f64::from(q[k])).abs() <= 5e-7 + 1e-12, "{p:?} vs {q:?}");
            }
        }
        for (p, q) in pf.iter().zip(&f) {
            assert_eq!(*p, q.map(|i| u64::from(i) + 1));
        }
        assert!(pf.iter().flatten().all(|&i| (1..=6).contains(&i)));
        // Vertices first, fixed 6 decimals.
        assert!(text.starts_with("v 0.423457 -0.200000 5.000000\n"), "{text}");
    }

    #[test]
    fn obj_rejects_bad_faces_and_vertices() {
        let v = [[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(matches!(
            write_obj(&v, &[[0, 1, 3]]),
            Err(Error::FaceIndexOutOfRange { index: 3, .. })
        ));
        let bad = [[0.0; 3], [f32::INFINITY, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(matches!(
            write_obj(&bad, &[[0, 1, 2]]),
            Err(Error::NonFiniteVertex { vertex: 1, .. })
        ));
        assert_eq!(write_obj(&[], &[]).expect("empty is fine"), "");
    }
}
