//! The render rows of `all`: a demo-sized overlay — 10 SMPL-sized closed meshes (6890
//! vertices, 13776 faces each) over a 1920×1080 photo — in three qualities, the side view, and
//! the GLB encoder, on one thread.

use grouprec_render::{
    Camera, GlbMesh, Image, MeshInstance, RenderOptions, Scene, Shading, palette, render, write_glb,
};

/// People of the scene.
pub const PEOPLE: usize = 10;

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

/// One person's mesh: vertices and triangles.
type Mesh = (Vec<[f32; 3]>, Vec<[u32; 3]>);

/// The crowd, its photo and the demo's camera (focal = the image diagonal).
#[derive(Debug)]
pub struct Crowd {
    people: Vec<Mesh>,
    photo: Image,
    camera: Camera,
}

/// Which picture a render row draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// The overlay on the photo, with this supersampling and shading.
    Front(u32, Shading),
    /// The side view on a white canvas (the demo's: 2×2 supersampling, smooth).
    Side,
}

impl Crowd {
    /// Ten people in a row, 5–7 m from the camera.
    pub fn new() -> Result<Self, grouprec_render::Error> {
        let (w, h) = (1920u32, 1080u32);
        let camera = Camera::pinhole(((w * w + h * h) as f32).sqrt(), w, h);
        let people: Vec<_> = (0..PEOPLE)
            .map(|i| {
                let x = -2.7 + 0.6 * i as f32;
                let z = 5.0 + (i % 3) as f32;
                body([x, 0.1, z], [0.25, 0.85, 0.15])
            })
            .collect();
        let photo: Vec<u8> = (0..w * h)
            .flat_map(|i| [(i % w * 255 / w) as u8, (i / w * 255 / h) as u8, 90, 255])
            .collect();
        Ok(Self { people, photo: Image::from_rgba8(w, h, photo)?, camera })
    }

    fn scene(&self) -> Scene<'_> {
        Scene {
            meshes: self
                .people
                .iter()
                .enumerate()
                .map(|(i, (v, f))| MeshInstance { vertices: v, faces: f, colour: palette(i) })
                .collect(),
        }
    }

    /// Draws `view` once; the pixels the meshes cover (a front view) or drawn (a side view).
    pub fn draw(&self, view: View) -> Result<usize, grouprec_render::Error> {
        let scene = self.scene();
        match view {
            View::Front(ssaa, shading) => {
                let opts = RenderOptions { ssaa, shading, ..RenderOptions::default() };
                let img = render(&scene, &self.camera, &opts, Some(&self.photo))?;
                Ok(img
                    .as_rgba8()
                    .chunks_exact(4)
                    .zip(self.photo.as_rgba8().chunks_exact(4))
                    .filter(|(a, b)| a != b)
                    .count())
            }
            View::Side => {
                let side = self.camera.side_view(scene.vertices());
                let img = render(&scene, &side, &RenderOptions::default(), None)?;
                Ok(img.as_rgba8().chunks_exact(4).filter(|p| p != &[255, 255, 255, 255]).count())
            }
        }
    }

    /// One GLB of every person; its size in bytes.
    pub fn glb(&self) -> Result<usize, grouprec_render::Error> {
        let meshes: Vec<GlbMesh> = self
            .people
            .iter()
            .enumerate()
            .map(|(i, (v, f))| GlbMesh {
                name: format!("person_{i}"),
                vertices: v,
                faces: f,
                colour: palette(i),
            })
            .collect();
        Ok(write_glb(&meshes)?.len())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_crowd_has_smpl_sized_meshes_and_every_view_draws_them() {
        let crowd = Crowd::new().unwrap();
        assert!(crowd.people.iter().all(|(v, f)| v.len() == 6890 && f.len() == 13776));
        for view in [View::Front(1, Shading::Flat), View::Front(2, Shading::Smooth), View::Side] {
            assert!(crowd.draw(view).unwrap() > 10_000, "{view:?}");
        }
        assert!(crowd.glb().unwrap() > PEOPLE * 6890 * 12, "vertex positions alone");
    }
}
