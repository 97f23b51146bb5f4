//! The SMPL body model — differentiable linear blend skinning in burn, native loaders for every
//! distributed layout, and a license-free surrogate — knowing nothing about networks or
//! datasets; the repository ships no licensed data.
//!
//! | official code | here |
//! |---|---|
//! | `utils/smpl_torch_batch.py::SMPLModel.forward` | [`Smpl::forward`], [`lbs::lbs`] |
//! | `SMPLModel.__init__` (reads `SMPL_NEUTRAL.pkl`) | [`load::load_pkl`] |
//! | `halpe=True` (`J_regressor_halpe.npy`) | [`SmplOutput::halpe`] |
//! | `constants.py` joint maps | [`joints`] |
#![warn(missing_docs)]

pub mod data;
pub mod error;
pub mod joints;
pub mod lbs;
pub mod load;
pub mod mesh;
pub mod rig;
mod smpl;
pub mod surrogate;

pub use data::{JointRegressor, SmplData};
pub use error::SmplError;
pub use smpl::{BodyModel, Pose, Smpl, SmplInput, SmplOutput};
