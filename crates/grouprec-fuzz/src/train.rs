//! Training configs (grouprec-train), which embed the `[data]` section.

use std::path::Path;

/// A TOML config: the first byte picks the training config or the `[data]` section alone.
pub fn toml(bytes: &[u8]) {
    let Some((&which, text)) = bytes.split_first() else { return };
    if which % 2 == 0 {
        let Ok(text) = std::str::from_utf8(text) else { return };
        if let Ok(config) = grouprec_train::TrainConfig::from_toml(text, Path::new("fuzz.toml")) {
            // What a run prints with --print-config, and reads back on resume.
            let _ = grouprec_train::TrainConfig::from_toml(&config.to_toml(), Path::new("x"));
            let _ = config.output_dir();
        }
    } else {
        crate::data::data_toml(text);
    }
}
