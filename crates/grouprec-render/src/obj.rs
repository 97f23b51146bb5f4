//! Wavefront OBJ, the mesh file the official demo writes per person (beside this crate's GLB).

use std::io::Write;

/// Writes a Wavefront OBJ: one `v x y z` line per vertex, then one `f a b c` line per face with
/// 1-based vertex indices — the format the official demo writes (`%f`, i.e. six decimals).
///
/// A trailing partial vertex (length not a multiple of 3) is an `InvalidInput` error.
pub fn write_obj(w: &mut impl Write, vertices: &[f64], faces: &[[u32; 3]]) -> std::io::Result<()> {
    if !vertices.len().is_multiple_of(3) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("vertex array of {} values is not [V, 3]", vertices.len()),
        ));
    }
    for v in vertices.chunks_exact(3) {
        writeln!(w, "v {:.6} {:.6} {:.6}", v[0], v[1], v[2])?;
    }
    for &[a, b, c] in faces {
        // Widen before adding one so index u32::MAX cannot overflow.
        writeln!(w, "f {} {} {}", u64::from(a) + 1, u64::from(b) + 1, u64::from(c) + 1)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_based_faces_and_six_decimals_as_the_official_demo() {
        let mut out = Vec::new();
        write_obj(&mut out, &[0.0, 1.5, -2.25, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0], &[[0, 1, 2]])
            .expect("in memory");
        let text = String::from_utf8(out).expect("utf-8");
        assert_eq!(
            text,
            "v 0.000000 1.500000 -2.250000\nv 1.000000 0.000000 0.000000\nv 0.000000 0.000000 1.000000\nf 1 2 3\n"
        );
        let parsed: Vec<f64> = text
            .lines()
            .take(3)
            .flat_map(|l| l[2..].split(' ').map(|x| x.parse::<f64>().expect("number")))
            .collect();
        assert_eq!(parsed, [0.0, 1.5, -2.25, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let mut sink = Vec::new();
        let err = write_obj(&mut sink, &[0.0; 4], &[]).expect_err("not [V, 3]");
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidInput);
        // The largest index still fits once made 1-based.
        write_obj(&mut sink, &[], &[[u32::MAX, 0, 0]]).expect("in memory");
        assert!(String::from_utf8(sink).expect("utf-8").contains("f 4294967296 1 1"));
    }
}
