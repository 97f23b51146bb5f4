//! Chooses a burn [`Device`] by name — the only place that maps the project's device names
//! (`cpu`, `ndarray`, `flex`, `wgpu`, `cuda`) to backends; libraries just take `&Device`.
//!
//! The GPU backends are cargo features (`wgpu`, `cuda`); a name whose backend is not compiled
//! in, or whose driver this machine lacks (`cuda` without `libcuda.so.1`), is an error here
//! rather than a panic at the first tensor.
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
    /// burn's CUDA backend on the first NVIDIA GPU (needs the `cuda` cargo feature and the
    /// NVIDIA driver at run time; no CUDA toolkit is needed to build).
    Cuda,
}

/// The CPU backend `cpu` resolves to: flex measured faster than ndarray for SMPL forward
/// (`grouprec-bench all --rows smpl --device …`, numbers in the README).
pub const FASTEST_CPU: DeviceName = DeviceName::Flex;

/// All names, in the order help texts list them.
pub const ALL_DEVICE_NAMES: [DeviceName; 5] =
    [DeviceName::Cpu, DeviceName::Ndarray, DeviceName::Flex, DeviceName::Wgpu, DeviceName::Cuda];

impl DeviceName {
    /// The spelling used in configs and flags.
    pub fn as_str(self) -> &'static str {
        match self {
            DeviceName::Cpu => "cpu",
            DeviceName::Ndarray => "ndarray",
            DeviceName::Flex => "flex",
            DeviceName::Wgpu => "wgpu",
            DeviceName::Cuda => "cuda",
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
    /// The name is none of `cpu`, `ndarray`, `flex`, `wgpu`, `cuda`.
    #[error("unknown device `{0}` (expected one of: cpu, ndarray, flex, wgpu, cuda)")]
    Unknown(String),
    /// `wgpu` was asked for but the binary was built without the `wgpu` feature.
    #[error("device `wgpu` is not available: rebuild with `--features wgpu`")]
    WgpuNotCompiled,
    /// `cuda` was asked for but the binary was built without the `cuda` feature.
    #[error("device `cuda` is not available: rebuild with `--features cuda`")]
    CudaNotCompiled,
    /// `cuda` is compiled in but this machine has no NVIDIA driver to run it.
    #[error("device `cuda` cannot start: {0}")]
    CudaUnavailable(String),
    /// The precision is not one the device computes in, or the device already made tensors in
    /// another (burn fixes a device's float type at its first tensor).
    #[error("device `{device}` cannot compute in {precision}: {reason}")]
    Precision {
        /// The device name.
        device: DeviceName,
        /// The precision asked for.
        precision: FloatPrecision,
        /// Why not.
        reason: String,
    },
}

/// The float type a device computes in: `f32` everywhere (the goldens' precision), `f16` /
/// `bf16` where the backend and adapter support them (the GPU check's half-precision rows).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum FloatPrecision {
    /// 32-bit IEEE floats.
    #[default]
    F32,
    /// 16-bit IEEE half floats.
    F16,
    /// bfloat16.
    Bf16,
}

impl FloatPrecision {
    /// The spelling used on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            FloatPrecision::F32 => "f32",
            FloatPrecision::F16 => "f16",
            FloatPrecision::Bf16 => "bf16",
        }
    }

    fn dtype(self) -> burn::tensor::FloatDType {
        match self {
            FloatPrecision::F32 => burn::tensor::FloatDType::F32,
            FloatPrecision::F16 => burn::tensor::FloatDType::F16,
            FloatPrecision::Bf16 => burn::tensor::FloatDType::BF16,
        }
    }
}

impl fmt::Display for FloatPrecision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for FloatPrecision {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "f32" => Ok(FloatPrecision::F32),
            "f16" => Ok(FloatPrecision::F16),
            "bf16" => Ok(FloatPrecision::Bf16),
            other => Err(format!("unknown precision `{other}` (expected f32, f16 or bf16)")),
        }
    }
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
        DeviceName::Cuda => cuda_device(),
    }
}

/// [`device`] computing in `precision`: the device's float type is set before its first
/// tensor, so every tensor and parameter made on it (weights imported from f32 files included)
/// is of that type. `F32` is [`device`] itself.
pub fn device_in(name: DeviceName, precision: FloatPrecision) -> Result<Device, DeviceError> {
    let mut device = device(name)?;
    if precision == FloatPrecision::F32 {
        return Ok(device);
    }
    let refuse = |reason: String| DeviceError::Precision { device: name, precision, reason };
    let dtype = precision.dtype();
    if !device.supports_dtype(dtype) {
        return Err(refuse("the backend or adapter does not support it".to_owned()));
    }
    device.configure(dtype).map_err(|e| refuse(e.to_string()))?;
    Ok(device)
}

/// Whether `name` computes here in `precision`: the device is made and one small sum is read
/// back and checked; `Err` says why not (not compiled in, no driver, no adapter, the precision
/// unsupported, a wrong result). A backend that panics while it starts (a broken adapter) is
/// reported, not propagated. Burn fixes a device's float type at its first tensor, so probe a
/// backend in one precision per process.
pub fn probe(name: DeviceName, precision: FloatPrecision) -> Result<(), String> {
    let device = device_in(name, precision).map_err(|e| e.to_string())?;
    let sum = std::panic::catch_unwind(|| {
        let t = burn::prelude::Tensor::<1>::from_floats([1.0, 2.0, 3.0], &device);
        t.sum().into_data().iter::<f32>().next()
    });
    match sum {
        Ok(Some(6.0)) => Ok(()),
        Ok(v) => Err(format!("1 + 2 + 3 computed as {v:?}")),
        Err(panic) => {
            let why = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_else(|| "unknown".to_owned());
            Err(format!("the backend failed to start: {}", why.lines().next().unwrap_or("")))
        }
    }
}

/// `grouprec devices`: one line per name, `NAME available in F32 (…)` or `NAME unavailable:
/// REASON`. `cpu` shares its backend's probe (burn fixes a device's float type once per
/// process, so every backend is probed once).
pub fn availability(precision: FloatPrecision) -> String {
    let mut probed: Vec<(DeviceName, Result<(), String>)> = Vec::new();
    let mut out = String::new();
    for name in ALL_DEVICE_NAMES {
        let backend = name.resolved();
        let result = match probed.iter().find(|(n, _)| *n == backend) {
            Some((_, r)) => r.clone(),
            None => {
                let r = probe(backend, precision);
                probed.push((backend, r.clone()));
                r
            }
        };
        let detail = match name {
            DeviceName::Cpu => format!(" (= {backend}; GEMM kernels {})", cpu_gemm_kernels()),
            _ => String::new(),
        };
        let line = match result {
            Ok(()) => format!("{:<8} available in {precision}{detail}\n", name.as_str()),
            Err(why) => format!("{:<8} unavailable: {why}\n", name.as_str()),
        };
        out.push_str(&line);
    }
    out
}

#[cfg(feature = "cuda")]
fn cuda_device() -> Result<Device, DeviceError> {
    // cudarc loads the driver lazily and panics at the first tensor when it is missing; the
    // check here turns that into an error at the name.
    match cuda_driver_missing() {
        Some(why) => Err(DeviceError::CudaUnavailable(why)),
        None => Ok(Device::cuda(0usize)),
    }
}

#[cfg(not(feature = "cuda"))]
fn cuda_device() -> Result<Device, DeviceError> {
    Err(DeviceError::CudaNotCompiled)
}

/// Whether this binary was built with burn's CUDA backend.
pub const fn cuda_compiled() -> bool {
    cfg!(feature = "cuda")
}

/// The NVIDIA driver library cudarc opens at run time.
const CUDA_DRIVER_LIBRARY: &str = "libcuda.so.1";

/// Why the NVIDIA driver library cannot be found, or `None` when it is there: the directories
/// of `LD_LIBRARY_PATH` and the usual system and container locations.
fn cuda_driver_missing() -> Option<String> {
    let from_env: Vec<std::path::PathBuf> = std::env::var_os("LD_LIBRARY_PATH")
        .map(|v| std::env::split_paths(&v).collect())
        .unwrap_or_default();
    let system = [
        "/usr/lib/x86_64-linux-gnu",
        "/usr/lib/aarch64-linux-gnu",
        "/usr/lib64",
        "/usr/lib",
        "/usr/local/nvidia/lib64",
        "/usr/lib/wsl/lib",
    ];
    let found = from_env
        .iter()
        .map(|d| d.as_path())
        .chain(system.iter().map(std::path::Path::new))
        .any(|d| d.join(CUDA_DRIVER_LIBRARY).exists());
    if found {
        None
    } else {
        Some(format!(
            "no NVIDIA driver found ({CUDA_DRIVER_LIBRARY} is in none of LD_LIBRARY_PATH, /usr/lib*, /usr/local/nvidia/lib64)"
        ))
    }
}

/// Why a CUDA run cannot happen on this machine, or `None` when it can be tried: the backend
/// must be compiled in and the NVIDIA driver installed.
pub fn cuda_unavailable_reason() -> Option<String> {
    if !cuda_compiled() {
        return Some("built without the `cuda` feature".to_owned());
    }
    cuda_driver_missing()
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

/// [`skip_or_fail`] for CUDA, with [`cuda_unavailable_reason`].
///
/// # Panics
///
/// As [`skip_or_fail`].
pub fn skip_or_fail_cuda(what: &str) -> bool {
    skip_or_fail("cuda", what, cuda_unavailable_reason())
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
        let err = "metal".parse::<DeviceName>().err().map(|e| e.to_string());
        assert_eq!(
            err.as_deref(),
            Some("unknown device `metal` (expected one of: cpu, ndarray, flex, wgpu, cuda)")
        );
        assert_eq!(DeviceName::Cpu.resolved(), FASTEST_CPU);
    }

    #[test]
    fn probes_say_what_runs_and_why_not() {
        assert_eq!(probe(DeviceName::Ndarray, FloatPrecision::F32), Ok(()));
        let table = availability(FloatPrecision::F32);
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines.len(), ALL_DEVICE_NAMES.len(), "{table}");
        assert!(
            lines[0].starts_with("cpu      available in f32 (= flex; GEMM kernels "),
            "{table}"
        );
        assert_eq!(lines[1], "ndarray  available in f32");
        if !cuda_compiled() {
            assert_eq!(
                probe(DeviceName::Cuda, FloatPrecision::F32),
                Err("device `cuda` is not available: rebuild with `--features cuda`".to_owned())
            );
        }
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

    #[cfg(not(feature = "cuda"))]
    #[test]
    fn cuda_without_feature_is_a_clear_error() {
        let err = device(DeviceName::Cuda).err().map(|e| e.to_string());
        assert_eq!(
            err.as_deref(),
            Some("device `cuda` is not available: rebuild with `--features cuda`")
        );
        assert_eq!(cuda_unavailable_reason().as_deref(), Some("built without the `cuda` feature"));
    }

    /// Without the driver the name is refused with the reason, not a panic at the first tensor;
    /// with it, the device computes.
    #[cfg(feature = "cuda")]
    #[test]
    fn cuda_is_refused_without_a_driver_and_computes_with_one() {
        match cuda_driver_missing() {
            Some(why) => {
                assert!(why.starts_with("no NVIDIA driver found (libcuda.so.1"), "{why}");
                let err = device(DeviceName::Cuda).err().map(|e| e.to_string());
                assert_eq!(err, Some(format!("device `cuda` cannot start: {why}")));
                assert_eq!(cuda_unavailable_reason(), Some(why));
            }
            None => {
                let device = device(DeviceName::Cuda).expect("cuda");
                let t = burn::prelude::Tensor::<1>::from_floats([1.0, 2.0, 3.0], &device);
                let s: f32 = t.sum().into_scalar();
                assert_eq!(s, 6.0);
            }
        }
    }

    #[cfg(not(feature = "wgpu"))]
    #[test]
    fn wgpu_without_feature_is_a_clear_error() {
        assert!(matches!(device(DeviceName::Wgpu), Err(DeviceError::WgpuNotCompiled)));
        assert!(wgpu_unavailable_reason().is_some());
    }
}
