//! Times a demo-sized overlay: 10 SMPL-sized closed meshes (6890 vertices, 13776 faces each)
//! over a 1920×1080 photo, plus the side view and the GLB encoder, on one thread.
//!
//! `cargo run --release -p grouprec-render --example crowd_bench`

use std::time::Instant;

use grouprec_render::{
    Camera, GlbMesh, Image, MeshInstance, RenderOptions, Scene, Shading, palette, render, write_glb,
};

/// A closed UV ellipsoid with SMPL's vertex and face counts: 2 poles + 84 rings × 82 segments
/// = 6890 vertices, 2 × 82 × 84 = 13776 triangles.
fn body(centre: [f32; 3], radii: [f32; 3]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let (rings, segments) = (84u32, 82u32);
    let mut v = vec![[centre[0], centre[1] - radii[1], centre[2]]];
    for r in 1..=rings {
        let theta = std::f32::consts::PI * r as f32 / (rings + 1) as f32;
        for s in 0..segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            v.push([
                centre[0] + radii[0] * theta.sin() * phi.cos(),
                centre[1] - radii[1] * theta.cos(),
                centre[2] + radii[2] * theta.sin() * phi.sin(),
            ]);
        }
    }
    v.push([centre[0], centre[1] + radii[1], centre[2]]);
    let ring = |r: u32, s: u32| 1 + (r - 1) * segments + s % segments;
    let bottom = v.len() as u32 - 1;
    let mut f = Vec::new();
    for s in 0..segments {
        f.push([0, ring(1, s + 1), ring(1, s)]);
        f.push([bottom, ring(rings, s), ring(rings, s + 1)]);
        for r in 1..rings {
            let (a, b, c, d) = (ring(r, s), ring(r, s + 1), ring(r + 1, s), ring(r + 1, s + 1));
            f.extend([[a, b, d], [a, d, c]]);
        }
    }
    (v, f)
}

/// Best of `n` runs, milliseconds.
fn best_ms(n: usize, mut f: impl FnMut()) -> f64 {
    (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() -> Result<(), grouprec_render::Error> {
    let (w, h) = (1920u32, 1080u32);
    // The demo's focal: the image diagonal.
    let camera = Camera::pinhole(((w * w + h * h) as f32).sqrt(), w, h);
    let people: Vec<_> = (0..10)
        .map(|i| {
            let x = -2.7 + 0.6 * i as f32;
            let z = 5.0 + (i % 3) as f32;
            body([x, 0.1, z], [0.25, 0.85, 0.15])
        })
        .collect();
    assert!(people.iter().all(|(v, f)| v.len() == 6890 && f.len() == 13776));
    let scene = Scene {
        meshes: people
            .iter()
            .enumerate()
            .map(|(i, (v, f))| MeshInstance { vertices: v, faces: f, colour: palette(i) })
            .collect(),
    };
    let photo: Vec<u8> = (0..w * h)
        .flat_map(|i| [(i % w * 255 / w) as u8, (i / w * 255 / h) as u8, 90, 255])
        .collect();
    let photo = Image::from_rgba8(w, h, photo)?;
    for (ssaa, shading) in [(1, Shading::Flat), (1, Shading::Smooth), (2, Shading::Smooth)] {
        let opts = RenderOptions { ssaa, shading, ..RenderOptions::default() };
        let mut covered = 0;
        let ms = best_ms(5, || {
            let img = render(&scene, &camera, &opts, Some(&photo)).expect("valid scene");
            covered = img
                .as_rgba8()
                .chunks_exact(4)
                .zip(photo.as_rgba8().chunks_exact(4))
                .filter(|(a, b)| a != b)
                .count();
        });
        println!("front view, ssaa {ssaa}, {shading:?}: {ms:.1} ms ({covered} pixels drawn)");
    }
    let side = camera.side_view(scene.vertices());
    let ms = best_ms(5, || {
        render(&scene, &side, &RenderOptions::default(), None).expect("valid scene");
    });
    println!("side view, ssaa 2, Smooth, white canvas: {ms:.1} ms");
    let meshes: Vec<GlbMesh> = people
        .iter()
        .enumerate()
        .map(|(i, (v, f))| GlbMesh {
            name: format!("person_{i}"),
            vertices: v,
            faces: f,
            colour: palette(i),
        })
        .collect();
    let mut bytes = 0;
    let ms = best_ms(5, || bytes = write_glb(&meshes).expect("valid meshes").len());
    println!("one GLB of 10 people: {ms:.1} ms ({bytes} bytes)");
    Ok(())
}
