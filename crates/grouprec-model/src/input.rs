//! The per-batch input of the relation head (the official `data` dict entries it reads).

use burn::prelude::*;
use grouprec_geometry::CameraBatch;

use crate::config::ConfigError;

/// The per-slot geometry of a batch of `B` group samples of `N` padded agent slots: which
/// slots hold people and each crop's camera — what the head reads besides the appearance.
///
/// Padding slots hold centre (0, 0), scale 0, `img_h = img_w = 0` and focal 1, as the official
/// loaders write them.
#[derive(Debug, Clone)]
pub struct Slots {
    /// 1 for real people, 0 for padding, `[B, N]`.
    pub valid: Tensor<2>,
    /// Crop centres in full-image pixels, `[B, N, 2]`.
    pub center: Tensor<3>,
    /// Crop scales (box side / 200), `[B, N]`.
    pub scale: Tensor<2>,
    /// Full-image heights, `[B, N]`.
    pub img_h: Tensor<2>,
    /// Full-image widths, `[B, N]`.
    pub img_w: Tensor<2>,
    /// Focal lengths in pixels, `[B, N]`.
    pub focal: Tensor<2>,
}

impl Slots {
    /// `[B, N]`.
    pub fn batch_slots(&self) -> [usize; 2] {
        self.valid.dims()
    }

    /// Checks that every tensor is `[B, N]` (`[B, N, 2]` for the centres), `bn` = `[B, N]`.
    pub fn check(&self, bn: [usize; 2]) -> Result<(), ConfigError> {
        let two = [
            ("valid", self.valid.dims()),
            ("scale", self.scale.dims()),
            ("img_h", self.img_h.dims()),
            ("img_w", self.img_w.dims()),
            ("focal", self.focal.dims()),
        ];
        for (name, dims) in two {
            if dims != bn {
                return Err(ConfigError::Input(format!("{name} is {dims:?}, expected {bn:?}")));
            }
        }
        if self.center.dims() != [bn[0], bn[1], 2] {
            return Err(ConfigError::Input(format!("center is {:?}", self.center.dims())));
        }
        Ok(())
    }

    /// The valid mask on the host, row-major `(B, N)`.
    pub fn valid_host(&self) -> Vec<f32> {
        self.valid.clone().into_data().iter::<f32>().collect()
    }

    /// Flat row indices (into `B·N`) of the valid people, row-major over `(B, N)` — the
    /// official `[valid == 1]` gather order.
    pub fn valid_rows(&self) -> Vec<usize> {
        valid_rows(&self.valid_host())
    }

    /// The camera geometry of all `B·N` slots.
    pub fn camera(&self) -> CameraBatch {
        let [b, n] = self.batch_slots();
        let flat = |t: &Tensor<2>| t.clone().reshape([b * n]);
        CameraBatch {
            center: self.center.clone().reshape([b * n, 2]),
            scale: flat(&self.scale),
            img_hw: Tensor::stack(vec![flat(&self.img_h), flat(&self.img_w)], 1),
            focal: flat(&self.focal),
        }
    }
}

/// Input of [`crate::RelationHead::forward`]: backbone features and the slots they fill.
#[derive(Debug, Clone)]
pub struct RelationHeadInput {
    /// Backbone features `q`, `[B, N, 2048]` (zero in padding slots).
    pub features: Tensor<3>,
    /// Which slots hold people, and their cameras.
    pub slots: Slots,
}

impl RelationHeadInput {
    /// `[B, N]`.
    pub fn batch_slots(&self) -> [usize; 2] {
        let [b, n, _] = self.features.dims();
        [b, n]
    }

    /// Checks that every tensor agrees on `(B, N)`.
    pub fn check(&self) -> Result<(), ConfigError> {
        self.slots.check(self.batch_slots())
    }

    /// The valid mask on the host, row-major `(B, N)`.
    pub fn valid_host(&self) -> Vec<f32> {
        self.slots.valid_host()
    }

    /// Flat row indices (into `B·N`) of the valid people ([`Slots::valid_rows`]).
    pub fn valid_rows(&self) -> Vec<usize> {
        self.slots.valid_rows()
    }

    /// The camera geometry of all `B·N` slots.
    pub fn camera(&self) -> CameraBatch {
        self.slots.camera()
    }
}

/// Indices of the entries `> 0.5` of a host mask.
pub fn valid_rows(valid: &[f32]) -> Vec<usize> {
    valid.iter().enumerate().filter(|(_, v)| **v > 0.5).map(|(i, _)| i).collect()
}

/// Rows `rows` of `t` (along dim 0); works for an empty selection.
pub(crate) fn gather_rows<const D: usize>(t: Tensor<D>, rows: &[usize]) -> Tensor<D> {
    let device = t.device();
    if rows.is_empty() {
        let mut dims = t.dims();
        dims[0] = 0;
        return Tensor::zeros(dims, &device);
    }
    let idx: Vec<i32> = rows.iter().map(|&r| r as i32).collect();
    t.select(0, Tensor::<1, Int>::from_ints(idx.as_slice(), &device))
}

/// The camera geometry of the selected rows.
pub(crate) fn gather_camera(camera: &CameraBatch, rows: &[usize]) -> CameraBatch {
    CameraBatch {
        center: gather_rows(camera.center.clone(), rows),
        scale: gather_rows(camera.scale.clone(), rows),
        img_hw: gather_rows(camera.img_hw.clone(), rows),
        focal: gather_rows(camera.focal.clone(), rows),
    }
}
