//! Winograd F(4×4, 3×3) convolution (Lavin & Gray 2016, interpolation points 0, ±1, ±2, ∞):
//! each 6×6 input tile `d` gives a 4×4 output tile `Aᵀ[(G g Gᵀ) ⊙ (Bᵀ d B)]A`, so the
//! 144 multiplies per tile and channel pair of a direct 3×3 convolution become 36, done as
//! 36 independent GEMMs (one per tile frequency) over the channels.
//!
//! Two schedules ([`Schedule`]), layouts row-major, `T` = 4×4 output tiles over the batch:
//! * [`Schedule::TileRows`] — per-thread blocks of `tb` tiles (whole tile rows, across
//!   images): transformed weights `U` `[K][36][C]` once per call (frequency `ξ`'s `K × C`
//!   left operand has row stride `36·C`); the block's transformed input `[36][C][tb + L]`
//!   and products `[36][K][tb]`, ≈ 512 KiB together, written and read while in cache.
//! * [`Schedule::OutputChannels`] — the whole transformed input `[C][36][T]` once (split
//!   over channels across threads; frequency `ξ`'s `C × T` right operand has row stride
//!   `36·T`), then each thread's output channels `KC` at a time: their transformed weights
//!   `[KC][36][C]` and products `[36][KC][T]`, so the full `U` (4× the weights) is never
//!   written out.
//!
//! Accuracy: the transforms run in f32; their coefficients (integers ≤ 8 for the input and
//! output, 1/4, 1/6, 1/12, 1/24 for the weights) lose about 3 bits against a direct
//! convolution: the tests hold both schedules to 2e-6 relative L2 of a direct convolution,
//! the full-model goldens to their 1e-3.

use multiversion::multiversion;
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
    // A plain loop, not `std::array::from_fn`: core's generic `from_fn` machinery is not
    // always inlined, and out of line it runs without the multiversioned caller's AVX2.
    let mut v = [0.0f32; L];
    for (l, x) in v.iter_mut().enumerate() {
        *x = f(l);
    }
    v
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

/// `U = G g Gᵀ` of the kernels of `weight` (`[k][C][3][3]`, any number `k` of output
/// channels) into `u` (`[k][36][C]`), each output channel's `36 × C` block with `kernel_row`.
fn transform_weights(weight: &[f32], c_in: usize, u: &mut [f32], parallel: bool) {
    let kernel_row = |(k, u_k): (usize, &mut [f32])| {
        transform_kernel_row(&weight[k * c_in * 9..][..c_in * 9], c_in, u_k)
    };
    if parallel {
        u.par_chunks_mut(XI * c_in).enumerate().for_each(kernel_row);
    } else {
        u.chunks_mut(XI * c_in).enumerate().for_each(kernel_row);
    }
}

/// `U = G g Gᵀ` of one output channel's `C` kernels (`w_k`: `[C][3][3]`) into `u_k`
/// (`[36][C]`), `L` input channels at a time.
#[multiversion(targets("x86_64+avx+avx2+fma"))]
fn transform_kernel_row(w_k: &[f32], c_in: usize, u_k: &mut [f32]) {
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
}

/// The six input rows under one tile row, zero-padded: row `r` of tile row `i` is image row
/// `4i + r − top` (zeros outside the image) at `[r·pitch ..]`, with `left` zeros before it
/// and zeros after it up to `pitch`, so that every tile group reads one fixed-size run
/// without bounds tests: with any left padding the first group of every tile row starts in
/// it, and a per-pixel bounds-tested gather does not vectorize.
#[derive(Debug)]
struct TileRowInput {
    buf: Vec<f32>,
    pitch: usize,
}

impl TileRowInput {
    fn new(shape: &Conv3x3Shape) -> Self {
        let (_, tw) = shape.tiles();
        // The last group starts at column 4·(tw − 1) at most and reads RUN values.
        let pitch = M * tw + RUN;
        TileRowInput { buf: vec![0.0; A * pitch], pitch }
    }

    /// Loads tile row `i` of `plane` (one input channel of one image).
    #[inline(always)]
    fn load(&mut self, plane: &[f32], shape: &Conv3x3Shape, i: usize) {
        let (h, w) = (shape.height, shape.width);
        let (top, left) = (shape.padding[0], shape.padding[1]);
        // Columns past `left + w` of every row stay zero from `new`; only the image part and
        // whole rows above/below the image change from one tile row to the next.
        let width = w.min(self.pitch - left);
        for (r, row) in self.buf.chunks_exact_mut(self.pitch).enumerate() {
            match (i * M + r).checked_sub(top).filter(|&y| y < h) {
                Some(y) => row[left..left + width].copy_from_slice(&plane[y * w..][..width]),
                None => row[left..left + width].fill(0.0),
            }
        }
    }

    /// `Bᵀ d B` of the `L` adjacent tiles from tile column `j0` (lanes past the row's
    /// last tile see zeros or the next tiles' pixels; they are never stored as results),
    /// as `v[ξ][lane]`.
    #[inline(always)]
    fn transform(&self, j0: usize) -> [Lanes; XI] {
        // d[r][s][l]: row r, column s of lane l's tile.
        let mut d = [[[0.0f32; L]; A]; A];
        for (r, d_r) in d.iter_mut().enumerate() {
            let run: &[f32; RUN] = self.buf[r * self.pitch + j0 * M..][..RUN]
                .try_into()
                .expect("a slice of RUN elements is a [f32; RUN]");
            for (s, d_rs) in d_r.iter_mut().enumerate() {
                *d_rs = lanes(|l| run[l * M + s]);
            }
        }
        // Columns, then rows.
        let mut tmp = [[[0.0f32; L]; A]; A];
        for s in 0..A {
            let col = bt(&[d[0][s], d[1][s], d[2][s], d[3][s], d[4][s], d[5][s]]);
            for r in 0..A {
                tmp[r][s] = col[r];
            }
        }
        let mut v = [[0.0f32; L]; XI];
        for (r, tmp_r) in tmp.iter().enumerate() {
            v[r * A..][..A].copy_from_slice(&bt(tmp_r));
        }
        v
    }
}

/// `V = Bᵀ d B` of every tile of input channel `c` in every image, into `v_c` (`[36][T]`),
/// `L` horizontally adjacent tiles at a time.
#[multiversion(targets("x86_64+avx+avx2+fma"))]
fn transform_input_channel(input: &[f32], shape: &Conv3x3Shape, c: usize, v_c: &mut [f32]) {
    let (th, tw) = shape.tiles();
    let t_all = shape.batch * th * tw;
    let plane_len = shape.height * shape.width;
    let mut rows = TileRowInput::new(shape);
    for n in 0..shape.batch {
        let plane = &input[(n * shape.channels_in + c) * plane_len..][..plane_len];
        for i in 0..th {
            rows.load(plane, shape, i);
            for j0 in (0..tw).step_by(L) {
                let nl = L.min(tw - j0);
                let v = rows.transform(j0);
                let t0 = (n * th + i) * tw + j0;
                // All L lanes are stored even when fewer tiles are left in this tile row
                // (HRNet's 6-tile rows: all of them): the lanes past `nl` land on the next
                // tile row's slots, which this loop fills later, and a fixed-size copy is a
                // few vector stores where a variable one is a `memcpy` call. Only the
                // plane's last group, which would run into the next frequency's plane,
                // stores `nl` lanes.
                let full = t0 + L <= t_all;
                for (xi, v) in v.iter().enumerate() {
                    let start = xi * t_all + t0;
                    if full {
                        store(&mut v_c[start..], v);
                    } else {
                        v_c[start..start + nl].copy_from_slice(&v[..nl]);
                    }
                }
            }
        }
    }
}

/// `V = Bᵀ d B` of the `C` channels of global tile rows `g0 .. g0 + rows` (tile row
/// `g = n·th + i` is row `i` of image `n`) into `v` (`[36][C][stride]`: frequency `ξ`'s
/// `C × tb` right operand is contiguous up to the `stride − tb ≥ L` columns of slack that
/// the last group's full-width stores run into).
#[multiversion(targets("x86_64+avx+avx2+fma"))]
fn transform_input_block(
    input: &[f32],
    shape: &Conv3x3Shape,
    g0: usize,
    rows: usize,
    stride: usize,
    v: &mut [f32],
) {
    let (th, tw) = shape.tiles();
    let c_in = shape.channels_in;
    let plane_len = shape.height * shape.width;
    let mut tile_row = TileRowInput::new(shape);
    for c in 0..c_in {
        for r in 0..rows {
            let (n, i) = ((g0 + r) / th, (g0 + r) % th);
            let plane = &input[(n * c_in + c) * plane_len..][..plane_len];
            tile_row.load(plane, shape, i);
            for j0 in (0..tw).step_by(L) {
                let tiles = tile_row.transform(j0);
                // Full L lanes even past the tile row's end: they land on the next tile
                // row's slots (written after this) or in the slack.
                for (xi, lanes) in tiles.iter().enumerate() {
                    store(&mut v[(xi * c_in + c) * stride + r * tw + j0..], lanes);
                }
            }
        }
    }
}

/// The first `L` values of `dst` set to `lanes` (a fixed-size copy: a few vector stores).
#[inline(always)]
fn store(dst: &mut [f32], lanes: &Lanes) {
    let dst: &mut Lanes = (&mut dst[..L]).try_into().expect("a slice of L elements is a [f32; L]");
    *dst = *lanes;
}

/// `p[ξ]` = the `L` values at `idx + ξ·xi_stride` of `m`, read as fixed-size loads (the
/// callers leave `L` values of slack after the last frequency, so every load is in bounds;
/// lanes past the tiles wanted hold whatever is there and are never written out).
#[inline(always)]
fn load(m: &[f32], idx: usize, xi_stride: usize) -> [[Lanes; A]; A] {
    let mut p = [[[0.0f32; L]; A]; A];
    for (r, p_r) in p.iter_mut().enumerate() {
        for (s, p_rs) in p_r.iter_mut().enumerate() {
            let at = idx + (r * A + s) * xi_stride;
            *p_rs =
                *<&Lanes>::try_from(&m[at..at + L]).expect("a slice of L elements is a [f32; L]");
        }
    }
    p
}

/// How [`conv3x3`] splits its work over threads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Schedule {
    /// Blocks of tile rows (across images), each thread transforming its block's input
    /// into a cache-sized buffer and computing every output channel of it: for layers with
    /// at least as many tiles as output channels (the activations outweigh the weights).
    TileRows,
    /// Output channels, each thread transforming its channels' weights a few at a time and
    /// multiplying them with the whole input transform (computed once, shared): for layers
    /// with more output channels than tiles (HRNet's branch 4, ResNet's layer 4, YOLOX's
    /// dark5), whose transformed weights would otherwise be written out and read back by
    /// every thread.
    OutputChannels,
}

impl Schedule {
    /// The schedule for `shape`.
    pub(crate) fn of(shape: &Conv3x3Shape) -> Self {
        let (th, tw) = shape.tiles();
        if shape.batch * th * tw >= shape.channels_out {
            Schedule::TileRows
        } else {
            Schedule::OutputChannels
        }
    }
}

/// Floats of transformed input plus products per tile-row block: 512 KiB, within the per-core
/// L2 of current x86 CPUs, so a block's transform is still in cache when its GEMMs read it
/// and their products when the output transform does.
const BLOCK_FLOATS: usize = 1 << 17;

/// Fewest tiles per block: below this the GEMMs' columns are too few to pay for streaming
/// their transformed weights from L3 once per block.
const MIN_BLOCK_TILES: usize = 32;

/// Output channels per weight-transform step of [`Schedule::OutputChannels`].
const KC: usize = 32;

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
    conv3x3_scheduled(input, weight, epilogue, shape, Schedule::of(shape))
}

/// [`conv3x3`] under a given schedule (both compute the same values; tests run each).
pub(crate) fn conv3x3_scheduled(
    input: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
    shape: &Conv3x3Shape,
    schedule: Schedule,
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
    match schedule {
        Schedule::TileRows => by_tile_rows(input, weight, epilogue, shape, &mut out),
        Schedule::OutputChannels => by_output_channels(input, weight, epilogue, shape, &mut out),
    }
    out
}

/// [`Schedule::TileRows`].
fn by_tile_rows(
    input: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
    shape: &Conv3x3Shape,
    out: &mut [f32],
) {
    let Conv3x3Shape { batch, channels_in: c_in, channels_out: k_out, .. } = *shape;
    let (h_out, w_out) = (shape.height_out(), shape.width_out());
    let (th, tw) = shape.tiles();
    let rows = batch * th;
    let threads = rayon::current_num_threads();
    // Tile rows per block: the budget's worth, at least MIN_BLOCK_TILES tiles, and at most
    // a thread's share so that every thread has a block.
    let per_row = XI * (c_in + k_out) * tw;
    let rb = (BLOCK_FLOATS / per_row).max(MIN_BLOCK_TILES.div_ceil(tw));
    // Rounded up to a multiple of 16 tiles where that keeps the block within 3× the budget:
    // gemm runs the row-major products transposed, with the tiles as its 16-row register
    // tiles, so a block of 36 tiles (HRNet's 3 × 12 or 6 × 6) would leave a remainder of 4
    // to a narrower kernel. Past 3× the budget (ResNet's 14-tile rows would round to 112
    // tiles, YOLOX's 90-tile rows to 720) the block no longer stays in cache, which costs
    // more than the remainder.
    let rounded = rb.next_multiple_of(16 / gcd(tw, 16));
    let rb = if rounded * per_row <= 3 * BLOCK_FLOATS { rounded } else { rb };
    let rb = rb.min(rows.div_ceil(threads)).max(1);
    let blocks = rows.div_ceil(rb);
    // Each block's output: the `M`-row strip of tile row `g0 + r` in the plane of output
    // channel `k`, at `[r·K + k]`.
    let mut strips: Vec<Vec<Option<&mut [f32]>>> =
        (0..blocks).map(|b| (0..rb.min(rows - b * rb) * k_out).map(|_| None).collect()).collect();
    for (p, plane) in out.chunks_mut(h_out * w_out).enumerate() {
        let (n, k) = (p / k_out, p % k_out);
        for (i, strip) in plane.chunks_mut(M * w_out).enumerate() {
            let g = n * th + i;
            strips[g / rb][(g % rb) * k_out + k] = Some(strip);
        }
    }
    with_scratch(&WEIGHTS, k_out * XI * c_in, |u| {
        transform_weights(weight, c_in, u, true);
        let u = &*u;
        strips.into_par_iter().enumerate().for_each(|(b, mut strips)| {
            let g0 = b * rb;
            let nr = rb.min(rows - g0);
            let tb = nr * tw;
            let stride = tb + L;
            with_scratch(&INPUT, XI * c_in * stride, |v| {
                transform_input_block(input, shape, g0, nr, stride, v);
                with_scratch(&PRODUCTS, XI * k_out * tb + L, |m| {
                    let v = Transformed { v, xi_stride: c_in * stride, row_stride: stride };
                    frequency_products(m, u, k_out, c_in, v, tb);
                    write_block(m, k_out, tb, tw, shape.width_out(), epilogue, &mut strips);
                })
            })
        });
    });
}

/// A transformed input as the GEMMs read it: frequency `ξ`'s `C × cols` right operand
/// starts at `ξ · xi_stride` of `v`, its rows `row_stride` apart.
#[derive(Debug, Clone, Copy)]
struct Transformed<'a> {
    v: &'a [f32],
    xi_stride: usize,
    row_stride: usize,
}

/// The 36 GEMMs `m[ξ] = U[ξ] · V[ξ]` of both schedules: `u` holds `rows` output channels'
/// transformed weights (`[rows][36][C]`), `m` receives `[36][rows][cols]`.
fn frequency_products(
    m: &mut [f32],
    u: &[f32],
    rows: usize,
    c_in: usize,
    v: Transformed,
    cols: usize,
) {
    for xi in 0..XI {
        matmul(
            &mut m[xi * rows * cols..],
            View { rows, cols, row_stride: cols },
            &u[xi * c_in..],
            View { rows, cols: c_in, row_stride: XI * c_in },
            &v.v[xi * v.xi_stride..],
            View { rows: c_in, cols, row_stride: v.row_stride },
        );
    }
}

/// Greatest common divisor.
fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// [`Schedule::OutputChannels`].
fn by_output_channels(
    input: &[f32],
    weight: &[f32],
    epilogue: &Epilogue,
    shape: &Conv3x3Shape,
    out: &mut [f32],
) {
    let Conv3x3Shape { batch, channels_in: c_in, channels_out: k_out, .. } = *shape;
    let (h_out, w_out) = (shape.height_out(), shape.width_out());
    let (th, tw) = shape.tiles();
    let t_all = batch * th * tw;
    let threads = rayon::current_num_threads();
    let chunks = threads.min(k_out.div_ceil(KC)).max(1);
    let kc = k_out.div_ceil(chunks);
    // Each task's output planes, image-major: `[n·kn + (k − k0)]`.
    let mut tasks: Vec<(usize, Vec<&mut [f32]>)> =
        (0..k_out.div_ceil(kc)).map(|c| (c * kc, Vec::new())).collect();
    for (p, plane) in out.chunks_mut(h_out * w_out).enumerate() {
        tasks[(p % k_out) / kc].1.push(plane);
    }
    with_scratch(&INPUT, c_in * XI * t_all, |v| {
        v.par_chunks_mut(XI * t_all)
            .enumerate()
            .for_each(|(c, v_c)| transform_input_channel(input, shape, c, v_c));
        let v = &*v;
        tasks.into_par_iter().for_each(|(k0, mut planes)| {
            let kn = kc.min(k_out - k0);
            for ks in (k0..k0 + kn).step_by(KC) {
                let ksn = KC.min(k0 + kn - ks);
                with_scratch(&WEIGHTS, ksn * XI * c_in, |u| {
                    transform_weights(&weight[ks * c_in * 9..][..ksn * c_in * 9], c_in, u, false);
                    with_scratch(&PRODUCTS, XI * ksn * t_all + L, |m| {
                        let v = Transformed { v, xi_stride: t_all, row_stride: XI * t_all };
                        frequency_products(m, u, ksn, c_in, v, t_all);
                        write_planes(m, shape, epilogue, ks, ksn, (k0, kn), &mut planes);
                    })
                })
            }
        });
    });
}

/// The output transform of a [`Schedule::TileRows`] block: `m` holds the products
/// (`[36][K][tb]`, `L` values of slack), `strips[r·K + k]` the output strip of the block's
/// tile row `r` in output channel `k`.
#[multiversion(targets("x86_64+avx+avx2+fma"))]
fn write_block(
    m: &[f32],
    k_out: usize,
    tb: usize,
    tw: usize,
    w_out: usize,
    epilogue: &Epilogue,
    strips: &mut [Option<&mut [f32]>],
) {
    for k in 0..k_out {
        for (r, strip) in strips.iter_mut().skip(k).step_by(k_out).enumerate() {
            let strip = strip.as_deref_mut().expect("every strip of the block is handed out");
            for j0 in (0..tw).step_by(L) {
                let p = load(m, k * tb + r * tw + j0, k_out * tb);
                let nl = L.min(tw - j0);
                write_tiles(&p, j0, nl, w_out, |row| epilogue.apply(k, row), strip);
            }
        }
    }
}

/// The output transform of one [`Schedule::OutputChannels`] step: `m` holds the products
/// of output channels `ks .. ks + ksn` (`[36][ksn][T]`, `L` values of slack), `planes` the
/// output planes of the task's channels `k0 .. k0 + kn` of every image (`[n·kn + k − k0]`).
#[multiversion(targets("x86_64+avx+avx2+fma"))]
fn write_planes(
    m: &[f32],
    shape: &Conv3x3Shape,
    epilogue: &Epilogue,
    ks: usize,
    ksn: usize,
    (k0, kn): (usize, usize),
    planes: &mut [&mut [f32]],
) {
    let (th, tw) = shape.tiles();
    let w_out = shape.width_out();
    let t_all = shape.batch * th * tw;
    for kl in 0..ksn {
        let k = ks + kl;
        for n in 0..shape.batch {
            let plane = &mut planes[n * kn + (k - k0)];
            for (i, strip) in plane.chunks_mut(M * w_out).enumerate() {
                for j0 in (0..tw).step_by(L) {
                    let t = (n * th + i) * tw + j0;
                    let p = load(m, kl * t_all + t, ksn * t_all);
                    let nl = L.min(tw - j0);
                    write_tiles(&p, j0, nl, w_out, |row| epilogue.apply(k, row), strip);
                }
            }
        }
    }
}

/// `y = Aᵀ p A` of the `nl` horizontally adjacent tiles from tile column `j0` of one tile
/// row into its output `strip` (`M` rows of `w_out`, fewer at the bottom edge), `epilogue`
/// applied to each row's values before they are written.
#[inline(always)]
fn write_tiles(
    p: &[[Lanes; A]; A],
    j0: usize,
    nl: usize,
    w_out: usize,
    epilogue: impl Fn(&mut [f32]),
    strip: &mut [f32],
) {
    // Columns, then rows.
    let mut tmp = [[[0.0f32; L]; A]; M];
    for s in 0..A {
        let col = at(&[p[0][s], p[1][s], p[2][s], p[3][s], p[4][s], p[5][s]]);
        for r in 0..M {
            tmp[r][s] = col[r];
        }
    }
    for (tmp_r, out_row) in tmp.iter().zip(strip.chunks_exact_mut(w_out)) {
        let row = at(tmp_r);
        // Lane l's 4 columns side by side, the epilogue on all of them at once (a fixed-size
        // array compiles to straight vector code; lanes past `nl` are computed and dropped).
        let mut pixels = [0.0f32; L * M];
        for (l, tile) in pixels.chunks_exact_mut(M).enumerate() {
            for (s, px) in tile.iter_mut().enumerate() {
                *px = row[s][l];
            }
        }
        epilogue(&mut pixels);
        let start = j0 * M;
        let len = (nl * M).min(w_out - start);
        match <&mut [f32; L * M]>::try_from(&mut out_row[start..start + len]) {
            Ok(full) => *full = pixels,
            Err(_) => out_row[start..start + len].copy_from_slice(&pixels[..len]),
        }
    }
}
