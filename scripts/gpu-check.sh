#!/usr/bin/env bash
# The prepared GPU check (docs/gpu.md): parity over every golden and the speed of the model
# parts, SMPL, head training and the whole 1080p photo, on each GPU backend compiled in (wgpu,
# cuda), in f32 and f16, beside flex on the same machine's CPU. Nothing is built or downloaded:
# it runs from the bundle that scripts/gpu-bundle.sh makes (binaries, fixtures, Vulkan loader),
# or from a source tree whose release binaries are built.
#
#   gpu-check.sh OUT_DIR [--quick]
#
# OUT_DIR receives check.log (everything), one file per step, and summary.md. --quick: fewer
# iterations, rows and goldens (the CPU half in a minute; the GPU half sized for a software
# driver: SMPL, the small goldens, the detector alone, 8 people). Without a GPU the GPU half is
# refused with the reason and the script still exits 0 after the CPU half; GPU_CHECK_SOFTWARE=1
# runs the GPU half on a software Vulkan driver (lavapipe), to test the script itself.
# GPU_CHECK_BUDGET_S (default 540) bounds the whole run: each step's time limit is cut to what
# is left, and steps that find under 10 s left are listed as not run. The order puts first what
# matters most: the CPU parity, the GPU backends in f32, the CPU benchmarks, then f16.
# Exit status: 0 when every step that ran passed (parity rows included), 1 otherwise.
set -uo pipefail

usage() { echo "usage: $0 OUT_DIR [--quick]" >&2; exit 2; }
[ $# -ge 1 ] || usage
out=$1
shift
quick=0
for a in "$@"; do
  case "$a" in
    --quick) quick=1 ;;
    *) usage ;;
  esac
done
mkdir -p "$out" || exit 2
out=$(cd "$out" && pwd)
here=$(cd "$(dirname "$0")" && pwd)

# The bundle's layout, else a source tree (this script in scripts/).
if [ -x "$here/bin/grouprec-bench" ]; then
  bin=$here/bin
  reference=$here/fixtures/reference
  [ -d "$here/lib" ] && export LD_LIBRARY_PATH="$here/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
  # The NVIDIA Vulkan manifest, where the driver's library is here but its manifest is not.
  if ! ls /usr/share/vulkan/icd.d/nvidia*.json /etc/vulkan/icd.d/nvidia*.json >/dev/null 2>&1 \
    && ldconfig -p 2>/dev/null | grep -q 'libGLX_nvidia\.so\.0' && [ -z "${VK_ICD_FILENAMES:-}" ]; then
    export VK_ICD_FILENAMES=$here/icd/nvidia_icd.json
  fi
else
  root=$(cd "$here/.." && pwd)
  bin=${CARGO_TARGET_DIR:-$HOME/.cache/grouprec-target}/release
  reference=$root/tests/fixtures/reference
fi
export GROUPREC_REFERENCE_DIR=$reference
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
# One binary: grouprec-bench also has `parity` and `devices` (those of `grouprec`), so the
# bundle carries one ≈ 100 MB executable instead of two.
bench=$bin/grouprec-bench
log=$out/check.log
: >"$log"
failures=0
start=$(date +%s)
deadline=$((start + ${GPU_CHECK_BUDGET_S:-540}))

say() { echo "[gpu-check $(( $(date +%s) - start ))s] $*" | tee -a "$log" >&2; }

if [ ! -x "$bench" ]; then
  say "missing $bench: build with scripts/gpu-bundle.sh (or cargo build --release -p grouprec-bench --features wgpu)"
  exit 2
fi

# GPU memory in use (MiB) sampled every 100 ms while a step runs, where nvidia-smi exists.
sampler=""
start_sampler() {
  sampler=""
  if command -v nvidia-smi >/dev/null 2>&1; then
    nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits -lms 100 >"$1" 2>/dev/null &
    sampler=$!
  fi
}
stop_sampler() {
  if [ -n "$sampler" ]; then
    kill "$sampler" 2>/dev/null
    wait "$sampler" 2>/dev/null
    sampler=""
  fi
}

# step NAME TIMEOUT_S COMMAND...: runs it, its output in OUT_DIR/NAME.txt and check.log, with
# the peak GPU memory nvidia-smi saw (the baseline before the step subtracted).
step() {
  local name=$1 limit=$2
  shift 2
  local left=$((deadline - $(date +%s)))
  if [ "$left" -lt 10 ]; then
    say "$name: not run (the ${GPU_CHECK_BUDGET_S:-540} s budget is spent)"
    echo "| $name | not run (budget spent) | |" >>"$out/.steps"
    return 0
  fi
  [ "$left" -lt "$limit" ] && limit=$left
  local file=$out/$name.txt mem=$out/.$name.mem base=0
  if command -v nvidia-smi >/dev/null 2>&1; then
    base=$(nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits 2>/dev/null | head -1)
  fi
  say "$name: $*"
  local t0 rc
  t0=$(date +%s%N)
  start_sampler "$mem"
  timeout "$limit" "$@" >"$file" 2>&1
  rc=$?
  stop_sampler
  local ms secs
  ms=$(( ($(date +%s%N) - t0) / 1000000 ))
  secs=$((ms / 1000)).$(printf '%03d' $((ms % 1000)))
  local peak=""
  if [ -s "$mem" ]; then
    peak=$(sort -n "$mem" | tail -1)
    peak="; GPU memory peak $((peak - ${base:-0})) MiB above the $base MiB before"
  fi
  rm -f "$mem"
  cat "$file" >>"$log"
  if [ "$rc" -eq 0 ]; then
    say "$name: ok in ${secs}s$peak"
    echo "| $name | ok | $secs$peak |" >>"$out/.steps"
  else
    [ "$rc" -eq 124 ] && say "$name: timed out after ${limit}s" || say "$name: exit $rc"
    echo "| $name | FAILED (exit $rc) | $secs$peak |" >>"$out/.steps"
    failures=$((failures + 1))
  fi
  return 0
}
: >"$out/.steps"

if [ "$quick" -eq 1 ]; then
  iters=1
  rows=smpl,head,train
  gpu_rows=smpl
  gpu_iters=1
  crowd=8,256
  gpu_crowd=8
  # The goldens of the small models (the full-size backbones and YOLOX-X take minutes on a
  # software driver).
  only=(--only smpl_golden,geometry_golden,losses_golden,relation_head_golden,metrics_golden,sahi_golden)
  infer=(--yolox s --sizes 384x640)
  gpu_infer=(--yolox s --sizes 384x640 --detector-only)
else
  iters=5
  rows=hrnet,resnet50,yolox-800x1440,yolox-384x640,train,smpl,head
  gpu_rows=$rows
  gpu_iters=$((iters * 4))
  crowd=8,1000
  gpu_crowd=$crowd
  only=()
  infer=(--sizes 800x1440,384x640)
  gpu_infer=("${infer[@]}")
fi

# --- the machine --------------------------------------------------------------------------
# Each `devices` starts every backend (seconds for a GPU adapter): once per precision.
devices_f32=$("$bench" devices 2>&1)
{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "host: $(uname -srm)"
  lscpu 2>/dev/null | grep -E '^(Model name|CPU\(s\)|Flags)' | cut -c1-200
  [ -f "$here/MANIFEST" ] && cat "$here/MANIFEST"
  "$bench" --version
  echo "$devices_f32"
  if command -v nvidia-smi >/dev/null 2>&1; then
    nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm --format=csv
  fi
  command -v vulkaninfo >/dev/null 2>&1 && vulkaninfo --summary 2>/dev/null | grep -E 'deviceName|driverName|apiVersion'
} >"$out/machine.txt" 2>&1
cat "$out/machine.txt" >>"$log"

# The GPU backends this run may use: compiled in, and a GPU present (a software Vulkan driver
# only when asked for).
gpu_backends=()
gpu_refusal=""
if nvidia-smi -L 2>/dev/null | grep -q '^GPU '; then
  gpu_present=1
else
  gpu_present=0
fi
for backend in wgpu cuda; do
  status=$(echo "$devices_f32" | awk -v b="$backend" '$1 == b { $1 = ""; print substr($0, 2) }')
  case "$status" in
    available*)
      if [ "$gpu_present" -eq 1 ] || { [ "$backend" = wgpu ] && [ "${GPU_CHECK_SOFTWARE:-0}" = 1 ]; }; then
        gpu_backends+=("$backend")
      else
        gpu_refusal+="$backend: no GPU on this machine (nvidia-smi lists none; a software Vulkan driver is not one — GPU_CHECK_SOFTWARE=1 runs wgpu on it anyway); "
      fi
      ;;
    *) gpu_refusal+="$backend: ${status:-not listed}; " ;;
  esac
done

# --- the steps -------------------------------------------------------------------------
# The CPU half is flex on this machine's cores: the same-run baseline of the GPU rows.
cpu_benches() {
  step bench-all-flex 300 "$bench" all --device flex --rows "$rows" --iters "$iters"
  step bench-infer-flex 200 "$bench" infer --device flex "${infer[@]}" --iters 1
  step bench-crowd-flex 120 "$bench" crowd --device flex --sizes "$crowd" --iters 2
}

# gpu_half FLOAT: every GPU backend in that precision, where the adapter supports it.
gpu_half() {
  local float=$1 backend listing
  [ ${#gpu_backends[@]} -eq 0 ] && return 0
  if [ "$float" = f32 ]; then listing=$devices_f32; else listing=$("$bench" devices --float "$float" 2>&1); fi
  for backend in "${gpu_backends[@]}"; do
    if ! echo "$listing" | awk -v b="$backend" '$1 == b' | grep -q available; then
      say "$backend $float: not supported by the adapter (devices --float $float)"
      continue
    fi
    step "parity-$backend-$float" 300 "$bench" parity --device "$backend" --float "$float" --reference "$reference" "${only[@]}"
    step "bench-all-$backend-$float" 300 "$bench" all --device "$backend" --float "$float" --rows "$gpu_rows" --iters "$gpu_iters"
    step "bench-infer-$backend-$float" 200 "$bench" infer --device "$backend" --float "$float" "${gpu_infer[@]}" --iters "$gpu_iters"
    step "bench-crowd-$backend-$float" 200 "$bench" crowd --device "$backend" --float "$float" --sizes "$gpu_crowd" --iters "$((gpu_iters * 2))"
  done
}

step parity-flex 200 "$bench" parity --device flex --reference "$reference"
if [ ${#gpu_backends[@]} -eq 0 ]; then
  say "GPU half refused: ${gpu_refusal%; }"
fi
gpu_half f32
cpu_benches
gpu_half f16

# --- summary -----------------------------------------------------------------------------
{
  echo "# GPU check"
  echo
  sed 's/^/    /' "$out/machine.txt"
  echo
  echo "| step | result | seconds; GPU memory |"
  echo "|---|---|---|"
  cat "$out/.steps"
  echo
  [ ${#gpu_backends[@]} -eq 0 ] && echo "GPU half refused: ${gpu_refusal%; }" && echo
  for f in "$out"/parity-*.txt; do
    [ -f "$f" ] || continue
    echo "- $(basename "$f" .txt): $(grep -E '^[0-9]+ rows, ' "$f" || echo 'no report (see the file)')"
    grep -E '\| FAIL ' "$f" | head -20 | sed 's/^/    /'
  done
  echo
  for f in "$out"/bench-*.txt; do
    [ -f "$f" ] || continue
    echo "## $(basename "$f" .txt)"
    echo
    grep -E '^\|' "$f"
    grep -E '^device memory' "$f"
    echo
  done
  echo "Goals (issue #30): the whole 1080p 8-person frame (\"whole image, no files\", detector"
  echo "800×1440) ≥ 30 images/s in f32 and ≥ 60 in f16 on an H100; the head training step ≥ 20×"
  echo "the 2-core CPU's 59.5 samples/s (docs/performance.md) = 1190 samples/s."
} >"$out/summary.md"

say "done: $failures failed step(s); summary in $out/summary.md"
[ "$failures" -eq 0 ]
