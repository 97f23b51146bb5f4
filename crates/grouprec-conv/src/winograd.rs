//! Winograd F(4×4, 3×3) convolution (Lavin & Gray 2016, interpolation points 0, ±1, ±2, ∞):
//! each 6×6 input tile `d` gives a 4×4 output tile `Aᵀ[(G g Gᵀ) ⊙ (Bᵀ d B)]A`, so the
//! 144 multiplies per tile and channel pair of a direct 3×3 convolution become 36, done as
//! 36 independent GEMMs (one per tile frequency) over the channels.
//!
//! Layouts (row-major, `T` = number of 4×4 output tiles over the whole batch):
//! * transformed weights `U`: `[K][36][C]` — output-channel-major, so the transform splits
//!   over output channels; frequency `ξ`'s `K × C` left operand has row stride `36·C`;
//! * transformed input `V`: `[C][36][T]` — channel-major, so the input transform splits over
//!   channels across threads; frequency `ξ`'s `C × T` right operand is the strided view with
//!   row stride `36·T`;
//! * products `M`: per thread, `[36][kc][tb]` for its `kc` output channels and a block of
//!   `tb` tiles, small enough to stay in cache between the GEMMs and the output transform.
//!
//! Accuracy: the weight transform runs in f64; the input and output transforms' integer
//! coefficients (≤ 8) lose about 3 bits against a direct convolution, measured 1e-6-level
//! relative L2 on random layers (tests) and within the full-model goldens' 1e-3.

use rayon::prelude::*;

use crate::epilogue::Epilogue;
use crate::im2col::ConvShape;
use crate::scratch::{INPUT, PRODUCTS, WEIGHTS, with_scratch};
use crate::sgemm::{View, matmul};

/// Output tile side.
const M: usize = 4;
/// Input tile side (`M + 3 − 1`).
const A: usize = 6;
/// Frequencies per tile.
const XI: usize = A * A;

/// Shape and padding of one 3×3, stride-1 convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Conv3x3Shape {
    /// Batch size.
    pub batch: usize,
    /// Input channels.
    pub channels_in: usize,
    /// Output channels.
    pub channels_out: usize,
    /// Input height.
    pub height: usize,
    /// Input width.
    pub width: usize,
    /// Zero padding `(top, left, bottom, right)`, as burn's `PaddingConfig2d::Explicit`.
    pub padding: [usize; 4],
}

impl From<Conv3x3Shape> for ConvShape {
    fn from(s: Conv3x3Shape) -> Self {
        ConvShape {
            batch: s.batch,
            channels_in: s.channels_in,
            channels_out: s.channels_out,
            size: [s.height, s.width],
            kernel: [3, 3],
            stride: [1, 1],
            padding: s.padding,
        }
    }
}

impl Conv3x3Shape {
    /// Output height (`height + top + bottom − 2`); 0 when the padded input is under 3 rows.
    pub fn height_out(&self) -> usize {
        ConvShape::from(*self).size_out()[0]
    }

    /// Output width (`width + left + right − 2`).
    pub fn width_out(&self) -> usize {
        ConvShape::from(*self).size_out()[1]
    }

    fn tiles(&self) -> (usize, usize) {
        (self.height_out().div_ceil(M), self.width_out().div_ceil(M))
    }
}

/// Tiles transformed together, one per SIMD lane (AVX2: 8 × f32).
const L: usize = 8;

/// Input pixels under `L` adjacent tiles of one row.
const RUN: usize = (L - 1) * M + A;

/// A value per lane.
type Lanes = [f32; L];

#[inline(always)]
fn lanes(f: impl Fn(usize) -> f32) -> Lanes {
    std::array::from_fn(f)
}

/// `Bᵀ d` for one column (or row) of six lane vectors of 6×6 input tiles.
#[inline(always)]
fn bt(d: &[Lanes; A]) -> [Lanes; A] {
    [
        lanes(|l| 4.0 * d[0][l] - 5.0 * d[2][l] + d[4][l]),
        lanes(|l| -4.0 * (d[1][l] + d[2][l]) + d[3][l] + d[4][l]),
        lanes(|l| 4.0 * (d[1][l] - d[2][l]) - d[3][l] + d[4][l]),
        lanes(|l| 2.0 * (d[3][l] - d[1][l]) - d[2][l] + d[4][l]),
        lanes(|l| 2.0 * (d[1][l] - d[3][l]) - d[2][l] + d[4][l]),
        lanes(|l| 4.0 * d[1][l] - 5.0 * d[3][l] + d[5][l]),
    ]
}

/// `Aᵀ m` for one column (or row) of six lane vectors of 6×6 product tiles.
#[inline(always)]
fn at(m: &[Lanes; A]) -> [Lanes; M] {
    let s12 = lanes(|l| m[1][l] + m[2][l]);
    let d12 = lanes(|l| m[1][l] - m[2][l]);
    let s34 = lanes(|l| m[3][l] + m[4][l]);
    let d34 = lanes(|l| m[3][l] - m[4][l]);
    [
        lanes(|l| m[0][l] + s12[l] + s34[l]),
        lanes(|l| d12[l] + 2.0 * d34[l]),
        lanes(|l| s12[l] + 4.0 * s34[l]),
        lanes(|l| d12[l] + 8.0 * d34[l] + m[5][l]),
    ]
}

/// `G g` for one column (or row) of lane vectors of 3×3 kernels.
#[inline(always)]
fn g(k: &[Lanes; 3]) -> [Lanes; A] {
    const SIXTH: f32 = 1.0 / 6.0;
    const TWELFTH: f32 = 1.0 / 12.0;
    const TWENTY_FOURTH: f32 = 1.0 / 24.0;
    [
        lanes(|l| 0.25 * k[0][l]),
        lanes(|l| -SIXTH * (k[0][l] + k[1][l] + k[2][l])),
        lanes(|l| -SIXTH * (k[0][l] - k[1][l] + k[2][l])),
        lanes(|l| TWENTY_FOURTH * k[0][l] + TWELFTH * k[1][l] + SIXTH * k[2][l]),
        lanes(|l| TWENTY_FOURTH * k[0][l] - TWELFTH * k[1][l] + SIXTH * k[2][l]),
        k[2],
    ]
}

/// `U = G g Gᵀ` of every kernel into `u` (`[K][36][C]`: one `36 × C` block per output
/// channel, so the transform splits over output channels across threads), `L` input
/// channels at a time.
fn transform_weights(weight: &[f32], c_in: usize, u: &mut [f32]) {
    u.par_chunks_mut(XI * c_in).enumerate().for_each(|(k, u_k)| {
        let w_k = &weight[k * c_in * 9..][..c_in * 9];
        for c0 in (0..c_in).step_by(L) {
            let nl = L.min(c_in - c0);
            // w[r][s][l] = kernel (k, c0 + l) at row r, column s.
            let mut w = [[[0.0f32; L]; 3]; 3];
            for l in 0..nl {
                let kernel = &w_k[(c0 + l) * 9..][..9];
                for r in 0..3 {
                    for s in 0..3 {
                        w[r][s][l] = kernel[r * 3 + s];
                    }
                }
            }
            // Columns first: tmp[r][s] = (G g)[r][s], r < 6, s < 3.
            let mut tmp = [[[0.0f32; L]; 3]; A];
            for s in 0..3 {
                let col = g(&[w[0][s], w[1][s], w[2][s]]);
                for r in 0..A {
                    tmp[r][s] = col[r];
                }
            }
            for (r, tmp_r) in tmp.iter().enumerate() {
                for (s, v) in g(tmp_r).iter().enumerate() {
                    u_k[(r * A + s) * c_in + c0..][..nl].copy_from_slice(&v[..nl]);
                }
            }
        }
    });
}

/// `V = Bᵀ d B` of every tile of input channel `c` in every image, into `v_c` (`[36][T]`),
/// `L` horizontally adjacent tiles at a time.
fn transform_input_channel(input: &[f32], shape: &Conv3x3Shape, c: usize, v_c: &mut [f32]) {
    let (th, tw) = shape.tiles();
    let (h, w) = (shape.height as isize, shape.width as isize);
    let (pt, pl) = (shape.padding[0] as isize, shape.padding[1] as isize);
    let t_all = shape.batch * th * tw;
    let plane_len = shape.height * shape.width;
    for n in 0..shape.batch {
        let plane = &input[(n * shape.channels_in + c) * plane_len..][..plane_len];
        for i in 0..th {
            let y0 = (i * M) as isize - pt;
            for j0 in (0..tw).step_by(L) {
                let nl = L.min(tw - j0);
                let x0 = (j0 * M) as isize - pl;
                // d[r][s][l]: row r, column s of lane l's tile (zero outside the image).
                let mut d = [[[0.0f32; L]; A]; A];
                let x_last = x0 + ((nl - 1) * M + A) as isize;
                for (r, d_r) in d.iter_mut().enumerate() {
                    let y = y0 + r as isize;
                    if y < 0 || y >= h {
                        continue;
                    }
                    let row = &plane[y as usize * shape.width..][..shape.width];
                    if nl == L && x0 >= 0 && x_last <= w {
                        // The L tiles' windows overlap into one run of 4·L + 2 pixels: a
                        // fixed-size copy lets the gathers below compile without checks.
                        let run: &[f32; RUN] = row[x0 as usize..][..RUN]
                            .try_into()
                            .expect("a slice of RUN elements is a [f32; RUN]");
                        for (s, d_rs) in d_r.iter_mut().enumerate() {
                            *d_rs = lanes(|l| run[l * M + s]);
                        }
                    } else {
                        for (s, d_rs) in d_r.iter_mut().enumerate() {
                            for (l, v) in d_rs.iter_mut().enumerate().take(nl) {
                                let x = x0 + (l * M + s) as isize;
                                if x >= 0 && x < w {
                                    *v = row[x as usize];
                                }
                            }
                        }
                    }
                }
                // Columns, then rows.
                let mut tmp = [[[0.0f32; L]; A]; A];
                for s in 0..A {
                    let col = bt(&std::array::from_fn(|r| d[r][s]));
                    for r in 0..A {
                        tmp[r][s] = col[r];
                    }
                }
                let t0 = (n * th + i) * tw + j0;
                // All L lanes are stored even when fewer tiles are left in this tile row
                // (HRNet's 6-tile rows: all of them): the lanes past `nl` land on the next
                // tile row's slots, which this loop fills later, and a fixed-size copy is a
                // few vector stores where a variable one is a `memcpy` call — measured 13 %
                // of HRNet's samples in `memmove` before. Only the plane's last group,
                // which would run into the next frequency's plane, stores `nl` lanes.
                let full = t0 + L <= t_all;
                for (r, tmp_r) in tmp.iter().enumerate() {
                    for (s, v) in bt(tmp_r).iter().enumerate() {
                        let start = (r * A + s) * t_all + t0;
                        if full {
                            let dst: &mut Lanes = (&mut v_c[start..start + L])
                                .try_into()
                                .expect("a slice of L elements is a [f32; L]");
                            *dst = *v;
                        } else {
                            for (d, x) in v_c[start..start + nl].iter_mut().zip(v) {
                                *d = *x;
                            }
                        }
                    }
                }
            }
        }
    }
}

/// One thread's share of the output: channels `k0 .. k0 + kn` of images `n0 .. n1`.
#[derive(Debug, Clone, Copy)]
struct Task {
    k0: usize,
    kn: usize,
    n0: usize,
    n1: usize,
}

/// Splits the output over threads: by images when there are at least as many as threads
/// (each GEMM then has all output channels as rows, the shape its 16-row register tiles
/// like), else by output channels. Returns each task with the output planes it owns,
/// indexed `(n − n0)·kn + (k − k0)`.
fn split(
    out: &mut [f32],
    batch: usize,
    k_out: usize,
    plane: usize,
    threads: usize,
) -> Vec<(Task, Vec<&mut [f32]>)> {
    if batch >= threads {
        let per_task = batch.div_ceil(threads);
        out.chunks_mut(per_task * k_out * plane)
            .enumerate()
            .map(|(i, images)| {
                let n0 = i * per_task;
                let task = Task { k0: 0, kn: k_out, n0, n1: (n0 + per_task).min(batch) };
                (task, images.chunks_mut(plane).collect())
            })
            .collect()
    } else {
        let chunks = threads.min(k_out.div_ceil(16)).max(1);
        let kc = k_out.div_ceil(chunks);
        let mut tasks: Vec<(Task, Vec<&mut [f32]>)> = (0..k_out.div_ceil(kc))
            .map(|c| {
                (Task { k0: c * kc, kn: kc.min(k_out - c * kc), n0: 0, n1: batch }, Vec::new())
            })
            .collect();
        for (idx, p) in out.chunks_mut(plane).enumerate() {
            tasks[(idx % k_out) / kc].1.push(p);
        }
        tasks
    }
}

/// One 3×3, stride-1, ungrouped convolution of NCHW f32 data by Winograd F(4×4, 3×3).
///
/// # Shapes
/// - `input`: `[batch, channels_in, height, width]`, row-major
/// - `weight`: `[channels_out, channels_in, 3, 3]`
/// - `epilogue`: bias, BatchNorm and activation per output channel (`[channels_out]`)
/// - returns `[batch, channels_out, height_out, width_out]`
///
/// # Panics
/// When a slice's length disagrees with `shape` (a caller bug: [`crate::conv2d`] derives
/// `shape` from the tensors themselves).
pub fn conv3x3(
    input: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
    shape: &Conv3x3Shape,
) -> Vec<f32> {
    let Conv3x3Shape { batch, channels_in: c_in, channels_out: k_out, height, width, .. } = *shape;
    assert_eq!(input.len(), batch * c_in * height * width, "conv3x3: input length");
    assert_eq!(weight.len(), k_out * c_in * 9, "conv3x3: weight length");
    if let Some(k) = epilogue.channels() {
        assert_eq!(k, k_out, "conv3x3: epilogue channels");
    }
    let mut out = vec![0.0f32; batch * k_out * shape.height_out() * shape.width_out()];
    if out.is_empty() {
        return out;
    }
    let (th, tw) = shape.tiles();
    let t_all = batch * th * tw;
    with_scratch(&WEIGHTS, k_out * XI * c_in, |u| {
        transform_weights(weight, c_in, u);
        with_scratch(&INPUT, c_in * XI * t_all, |v| {
            v.par_chunks_mut(XI * t_all)
                .enumerate()
                .for_each(|(c, v_c)| transform_input_channel(input, shape, c, v_c));
            products(u, v, epilogue, shape, &mut out);
        })
    });
    out
}

/// The 36 GEMMs per tile block and the output transform, split over threads by [`split`].
fn products(u: &[f32], v: &[f32], epilogue: &Epilogue, shape: &Conv3x3Shape, out: &mut [f32]) {
    let Conv3x3Shape { batch, channels_in: c_in, channels_out: k_out, .. } = *shape;
    let (h_out, w_out) = (shape.height_out(), shape.width_out());
    let (th, tw) = shape.tiles();
    let t_all = batch * th * tw;
    let geometry = OutputGeometry { th, tw, h_out, w_out };
    let tasks = split(out, batch, k_out, h_out * w_out, rayon::current_num_threads());
    tasks.into_par_iter().for_each(|(task, mut planes)| {
        let Task { k0, kn, n0, n1 } = task;
        let (t_begin, t_end) = (n0 * th * tw, n1 * th * tw);
        // 36·kn·tb floats of products ≈ 1 MiB: written by the GEMMs, read back by the
        // output transform while still in cache.
        // (Budgets of 256 KiB to 16 MiB measured alike, within the machine's noise.)
        let tb = ((1 << 18) / (XI * kn)).clamp(48, 4096).min(t_end - t_begin);
        with_scratch(&PRODUCTS, XI * kn * tb, |m| {
            for t0 in (t_begin..t_end).step_by(tb) {
                let tn = tb.min(t_end - t0);
                for xi in 0..XI {
                    matmul(
                        &mut m[xi * kn * tn..],
                        View { rows: kn, cols: tn, row_stride: tn },
                        &u[(k0 * XI + xi) * c_in..],
                        View { rows: kn, cols: c_in, row_stride: XI * c_in },
                        &v[xi * t_all + t0..],
                        View { rows: c_in, cols: tn, row_stride: XI * t_all },
                    );
                }
                for kl in 0..kn {
                    let mut tl = 0;
                    while tl < tn {
                        let t = t0 + tl;
                        // L tiles of one tile row (a block may start or end mid-row).
                        let nl = L.min(tw - t % tw).min(tn - tl);
                        // L lanes are read wherever the buffer has them (lanes past `nl`
                        // are never written out): a fixed-size load, not a `memcpy` call.
                        let p: [[Lanes; A]; A] = std::array::from_fn(|r| {
                            std::array::from_fn(|s| {
                                let idx = ((r * A + s) * kn + kl) * tn + tl;
                                match m.get(idx..idx + L) {
                                    Some(run) => {
                                        run.try_into().expect("a slice of L elements is a [f32; L]")
                                    }
                                    None => {
                                        let mut lanes = [0.0f32; L];
                                        for (d, x) in lanes.iter_mut().zip(&m[idx..idx + nl]) {
                                            *d = *x;
                                        }
                                        lanes
                                    }
                                }
                            })
                        });
                        let plane = &mut planes[((t / (th * tw)) - n0) * kn + kl];
                        geometry.write(&p, t, nl, |row| epilogue.apply(k0 + kl, row), plane);
                        tl += nl;
                    }
                }
            }
        });
    });
}

/// Where the 4×4 output tiles go.
#[derive(Debug, Clone, Copy)]
struct OutputGeometry {
    th: usize,
    tw: usize,
    h_out: usize,
    w_out: usize,
}

impl OutputGeometry {
    /// `y = Aᵀ p A` of `nl` horizontally adjacent tiles starting at tile `t`, into the output
    /// plane of the image of `t`, each written row segment then passed to `epilogue`.
    #[inline(always)]
    fn write(
        &self,
        p: &[[Lanes; A]; A],
        t: usize,
        nl: usize,
        epilogue: impl Fn(&mut [f32]),
        plane: &mut [f32],
    ) {
        let (i, j0) = ((t / self.tw) % self.th, t % self.tw);
        // Columns, then rows.
        let mut tmp = [[[0.0f32; L]; A]; M];
        for s in 0..A {
            let col = at(&std::array::from_fn(|r| p[r][s]));
            for r in 0..M {
                tmp[r][s] = col[r];
            }
        }
        for (r, tmp_r) in tmp.iter().enumerate() {
            let y = i * M + r;
            if y >= self.h_out {
                break;
            }
            let row = at(tmp_r);
            let out_row = &mut plane[y * self.w_out..][..self.w_out];
            let segment = &mut out_row[j0 * M..(j0 * M + nl * M).min(self.w_out)];
            // Lane l's 4 columns (fewer at the right edge of the image).
            for (l, out_tile) in segment.chunks_mut(M).enumerate() {
                for (s, dst) in out_tile.iter_mut().enumerate() {
                    *dst = row[s][l];
                }
            }
            epilogue(segment);
        }
    }
}
