#!/usr/bin/env bash
# Makes the GPU check's bundle (docs/gpu.md): everything scripts/gpu-check.sh needs on a GPU
# machine that has no network and no Rust toolchain, in one archive of at most 64 MiB.
#
#   scripts/gpu-bundle.sh [OUT_DIR]        (default: target/gpu-bundle)
#
# OUT_DIR/gpu-bundle/ holds bin/grouprec-bench (release, stripped, x86-64, `--features wgpu`;
# it has `grouprec`'s `parity` and `devices`, so one ≈ 100 MB binary travels, not two),
# fixtures/reference/ (the goldens and body-model files the parity rows
# read), lib/libvulkan.so.1 (the Vulkan loader, for a machine that has the NVIDIA driver but not
# the loader), icd/nvidia_icd.json (the NVIDIA Vulkan driver's manifest, used only where the
# machine has none), gpu-check.sh and MANIFEST; OUT_DIR/gpu-bundle.tar.xz is the same packed.
#
# GPU_BUNDLE_CUDA=1 adds burn's CUDA backend (`--features cuda`). Its build downloads a
# prebuilt LLVM (cubecl-cuda's tracel-llvm-bundler) once per machine, so it needs network at
# build time; the default build does not.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
out=${1:-target/gpu-bundle}
mkdir -p "$out"
out=$(cd "$out" && pwd)
bundle=$out/gpu-bundle
limit=$((64 * 1024 * 1024))

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/grouprec-target}"
features=wgpu
if [ "${GPU_BUNDLE_CUDA:-0}" = 1 ]; then
  features=$features,cuda
fi
echo "[gpu-bundle] cargo build --release --locked -p grouprec-bench --features $features" >&2
cargo build --release --locked -p grouprec-bench --features "$features"

rm -rf "$bundle" "$out/gpu-bundle.tar.xz"
mkdir -p "$bundle/bin" "$bundle/fixtures" "$bundle/lib" "$bundle/icd"
objcopy --strip-all "$CARGO_TARGET_DIR/release/grouprec-bench" "$bundle/bin/grouprec-bench"
cp -r tests/fixtures/reference "$bundle/fixtures/reference"
cp scripts/gpu-check.sh "$bundle/gpu-check.sh"

# The Vulkan loader this build links at run time (wgpu opens libvulkan.so.1).
loader=$(ldconfig -p 2>/dev/null | awk '/libvulkan\.so\.1 .*x86-64/ { print $NF; exit }')
if [ -n "$loader" ]; then
  cp -L "$loader" "$bundle/lib/libvulkan.so.1"
else
  echo "[gpu-bundle] no libvulkan.so.1 here: the bundle relies on the GPU machine's loader" >&2
fi
# The NVIDIA driver ships this manifest with its Vulkan library; a container that mounts the
# driver's libraries without /usr/share/vulkan/icd.d gets it from here (gpu-check.sh points
# VK_ICD_FILENAMES at it only when the machine has no NVIDIA manifest).
cat >"$bundle/icd/nvidia_icd.json" <<'JSON'
{
    "file_format_version": "1.0.1",
    "ICD": {
        "library_path": "libGLX_nvidia.so.0",
        "api_version": "1.3.0"
    }
}
JSON

{
  echo "bundle: $(git rev-parse --short HEAD)$(git diff --quiet HEAD -- crates scripts Cargo.toml Cargo.lock || echo ' (with uncommitted changes)')"
  echo "built: $(date -u +%Y-%m-%dT%H:%M:%SZ) on $(uname -m) with $(rustc --version)"
  echo "features: $features"
} >"$bundle/MANIFEST"

XZ_OPT=-9 tar -C "$out" -cJf "$out/gpu-bundle.tar.xz" gpu-bundle
size=$(stat -c %s "$out/gpu-bundle.tar.xz")
echo "[gpu-bundle] $out/gpu-bundle.tar.xz: $((size / 1024 / 1024)) MiB ($(du -sh "$bundle" | cut -f1) unpacked)" >&2
if [ "$size" -gt "$limit" ]; then
  echo "[gpu-bundle] over the 64 MiB a GPU machine accepts" >&2
  exit 1
fi
