//! Weight files: torch checkpoints (zip or legacy pickle container) and safetensors, through
//! burn-store as the model crates import them.

use std::path::Path;

use grouprec_model::{RelationHead, RelationHeadConfig};

use crate::scratch;

thread_local! {
    /// The official relation head, built once per thread: only its architecture is used.
    static HEAD: RelationHead = RelationHeadConfig::official().init(&grouprec_device::ndarray());
}

fn import_all(path: &Path) {
    let _ = grouprec_detect::Checkpoint::open(path);
    HEAD.with(|head| {
        let _ = head.import(path);
    });
}

/// A torch checkpoint (`torch.save` zip, or the legacy pickle container).
pub fn torch_checkpoint(bytes: &[u8]) {
    import_all(&scratch::file("checkpoint.pth", bytes));
}

/// Model weights as safetensors (official keys).
pub fn safetensors(bytes: &[u8]) {
    import_all(&scratch::file("weights.safetensors", bytes));
}
