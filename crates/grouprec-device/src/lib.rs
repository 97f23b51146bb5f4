//! Chooses a burn [`Device`] by name — the only place that maps the project's device names
//! (`cpu`, `ndarray`, `flex`, `wgpu`) to backends; libraries just take `&Device`.
//!
//! `cpu` means the faster of the two CPU backends **as measured on the project's 2-core
//! reference machine** (`grouprec-bench all --rows smpl --device …`; see the README): currently [`FASTEST_CPU`].
#![warn(missing_docs)]

use std::fmt;
use std::str::FromStr;

use burn::prelude::Device;
// Only named to enable its AVX-512 kernels (feature `avx512`); the CPU backend calls it.
#[cfg(feature = "avx512")]
use gemm as _;

/// The SIMD width of the GEMM kernels the CPU backend (flex) runs on this machine: `AVX-512`
/// when the build has the `avx512` feature and the CPU has AVX-512F, else `AVX2` / `scalar`
/// as the CPU allows (gemm chooses at run time).
pub fn cpu_gemm_kernels() -> &'static str {
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    {
        if cfg!(feature = "avx512") && std::arch::is_x86_feature_detected!("avx512f") {
            return "AVX-512";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return "AVX2";
        }
    }
    "scalar"
}

/// A device name as written in config files and on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceName {
    /// The faster measured CPU backend ([`FASTEST_CPU`]).
    Cpu,
    /// burn-ndarray (deprecated in burn 0.22, kept because users asked for it).
    Ndarray,
    /// burn-flex, burn's pure-Rust CPU backend.
    Flex,
    /// wgpu (Vulkan/Metal/DX12; needs the `wgpu` cargo feature).
    Wgpu,
}

/// The CPU backend `cpu` resolves to: flex measured faster than ndarray for SMPL forward
/// (`grouprec-bench all --rows smpl --device …`, numbers in the README).
pub const FASTEST_CPU: DeviceName = DeviceName::Flex;

/// All names, in the order help texts list them.
pub const ALL_DEVICE_NAMES: [DeviceName; 4] =
    [DeviceName::Cpu, DeviceName::Ndarray, DeviceName::Flex, DeviceName::Wgpu];

impl DeviceName {
    /// The spelling used in configs and flags.
    pub fn as_str(self) -> &'static str {
        match self {
            DeviceName::Cpu => "cpu",
            DeviceName::Ndarray => "ndarray",
            DeviceName::Flex => "flex",
            DeviceName::Wgpu => "wgpu",
        }
    }

    /// `cpu` replaced by the concrete backend it stands for.
    pub fn resolved(self) -> DeviceName {
        match self {
            DeviceName::Cpu => FASTEST_CPU,
            other => other,
        }
    }
}

impl fmt::Display for DeviceName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A device name that is not known, or a backend that is not compiled in.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The name is none of `cpu`, `ndarray`, `flex`, `wgpu`.
    #[error("unknown device `{0}` (expected one of: cpu, ndarray, flex, wgpu)")]
    Unknown(String),
    /// `wgpu` was asked for but the binary was built without the `wgpu` feature.
    #[error("device `wgpu` is not available: rebuild with `--features wgpu`")]
    WgpuNotCompiled,
}

impl FromStr for DeviceName {
    type Err = DeviceError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ALL_DEVICE_NAMES
            .into_iter()
            .find(|d| d.as_str() == s.trim().to_ascii_lowercase())
            .ok_or_else(|| DeviceError::Unknown(s.to_owned()))
    }
}

/// The burn-ndarray device.
///
/// burn 0.22 deprecates ndarray in favour of flex; the users asked for ndarray as the test
/// backend, so this is the one place that calls the deprecated constructor.
#[allow(deprecated)]
pub fn ndarray() -> Device {
    Device::ndarray()
}

/// The burn-flex device.
pub fn flex() -> Device {
    Device::flex()
}

/// Creates the device a name stands for (without autodiff; call `.autodiff()` to train).
pub fn device(name: DeviceName) -> Result<Device, DeviceError> {
    match name.resolved() {
        DeviceName::Ndarray => Ok(ndarray()),
        DeviceName::Flex | DeviceName::Cpu => Ok(flex()),
        DeviceName::Wgpu => wgpu_device(),
    }
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device, DeviceError> {
    Ok(Device::wgpu(burn::prelude::DeviceKind::DefaultDevice))
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device() -> Result<Device, DeviceError> {
    Err(DeviceError::WgpuNotCompiled)
}

/// Whether this binary was built with the wgpu backend.
pub const fn wgpu_compiled() -> bool {
    cfg!(feature = "wgpu")
}

/// Why a wgpu run cannot happen on this machine, or `None` when it can be tried: the backend
/// must be compiled in and a Vulkan driver (real or Mesa's software lavapipe) installed.
pub fn wgpu_unavailable_reason() -> Option<String> {
    if !wgpu_compiled() {
        return Some("built without the `wgpu` feature".to_owned());
    }
    let dirs = ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d"];
    let has_icd = std::env::var_os("VK_ICD_FILENAMES").is_some()
        || dirs.iter().any(|d| {
            std::fs::read_dir(d)
                .map(|entries| {
                    entries.flatten().any(|e| e.path().extension().is_some_and(|x| x == "json"))
                })
                .unwrap_or(false)
        });
    if has_icd {
        None
    } else {
        Some("no Vulkan driver found (install mesa-vulkan-drivers for the software one)".to_owned())
    }
}

/// Environment variable listing backends whose tests must run (comma-separated, e.g.
/// `GROUPREC_REQUIRE=wgpu` on CI): a test of a listed backend that would skip fails instead.
pub const REQUIRE_ENV: &str = "GROUPREC_REQUIRE";

/// The skip rule of every test that needs a backend this machine may lack: `true` (after
/// printing `skipped: <what>: <reason>`) when `reason` says it cannot run, `false` when it can.
///
/// # Panics
///
/// When it cannot run and [`REQUIRE_ENV`] names `backend`: a silently skipped test must not pass
/// where the backend is required.
pub fn skip_or_fail(backend: &str, what: &str, reason: Option<String>) -> bool {
    let require = std::env::var(REQUIRE_ENV).unwrap_or_default();
    match skip_decision(backend, what, reason, &require) {
        Ok(None) => false,
        Ok(Some(message)) => {
            eprintln!("{message}");
            true
        }
        Err(message) => panic!("{message}"),
    }
}

/// [`skip_or_fail`] for wgpu, with [`wgpu_unavailable_reason`].
///
/// # Panics
///
/// As [`skip_or_fail`].
pub fn skip_or_fail_wgpu(what: &str) -> bool {
    skip_or_fail("wgpu", what, wgpu_unavailable_reason())
}

/// `Ok(None)`: run; `Ok(Some(message))`: skip; `Err(message)`: fail. `require` is the value of
/// [`REQUIRE_ENV`].
fn skip_decision(
    backend: &str,
    what: &str,
    reason: Option<String>,
    require: &str,
) -> Result<Option<String>, String> {
    let Some(reason) = reason else { return Ok(None) };
    let required = require.split(',').any(|name| name.trim().eq_ignore_ascii_case(backend));
    if required {
        Err(format!("{what} cannot run ({reason}) and {REQUIRE_ENV}={require} requires {backend}"))
    } else {
        Ok(Some(format!("skipped: {what}: {reason}")))
    }
}

/// The two CPU backends the numeric tests run on, named.
pub fn cpu_test_devices() -> [(DeviceName, Device); 2] {
    [(DeviceName::Ndarray, ndarray()), (DeviceName::Flex, flex())]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_is_an_error() {
        for name in ALL_DEVICE_NAMES {
            assert_eq!(name.as_str().parse::<DeviceName>().ok(), Some(name));
        }
        assert_eq!(" FLEX ".parse::<DeviceName>().ok(), Some(DeviceName::Flex));
        let err = "cuda".parse::<DeviceName>().err().map(|e| e.to_string());
        assert_eq!(
            err.as_deref(),
            Some("unknown device `cuda` (expected one of: cpu, ndarray, flex, wgpu)")
        );
        assert_eq!(DeviceName::Cpu.resolved(), FASTEST_CPU);
    }

    #[test]
    fn cpu_devices_compute() {
        for (name, device) in cpu_test_devices() {
            let t = burn::prelude::Tensor::<1>::from_floats([1.0, 2.0, 3.0], &device);
            let s: f32 = t.sum().into_scalar();
            assert_eq!(s, 6.0, "{name}");
        }
    }

    #[test]
    fn a_skip_fails_where_the_backend_is_required() {
        let why = || Some("no Vulkan driver found".to_owned());
        assert_eq!(skip_decision("wgpu", "the smoke test", None, "wgpu"), Ok(None));
        assert_eq!(skip_decision("wgpu", "the smoke test", None, ""), Ok(None));
        assert_eq!(
            skip_decision("wgpu", "the smoke test", why(), ""),
            Ok(Some("skipped: the smoke test: no Vulkan driver found".to_owned()))
        );
        assert_eq!(
            skip_decision("wgpu", "the smoke test", why(), "cuda"),
            Ok(Some("skipped: the smoke test: no Vulkan driver found".to_owned()))
        );
        for require in ["wgpu", "WGPU", "cuda, wgpu"] {
            assert_eq!(
                skip_decision("wgpu", "the smoke test", why(), require),
                Err(format!(
                    "the smoke test cannot run (no Vulkan driver found) and \
                     GROUPREC_REQUIRE={require} requires wgpu"
                ))
            );
        }
        assert!(!skip_or_fail("wgpu", "a test that can run", None));
    }

    #[cfg(not(feature = "wgpu"))]
    #[test]
    fn wgpu_without_feature_is_a_clear_error() {
        assert!(matches!(device(DeviceName::Wgpu), Err(DeviceError::WgpuNotCompiled)));
        assert!(wgpu_unavailable_reason().is_some());
    }
}
