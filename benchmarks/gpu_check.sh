#!/usr/bin/env bash
# Issue 16 device check, prepared on a CPU-only machine (never run there): correctness of the explicit
# solver on arch=cuda against the CPU tests' references and the CPU path, then the throughput benchmark.
# A few minutes on one H100 (cold kernel cache: the compiles are most of it). Run from the repo root:
#     OUT=out/gpu_check bash benchmarks/gpu_check.sh
set -u
OUT=${OUT:-out/gpu_check}
mkdir -p "$OUT"
export PYTHONPATH=$PWD TI_SKIP_VERSION_CHECK=ON TI_OFFLINE_CACHE_FILE_PATH=$OUT/ti_cache
PY=${PY:-python}
nvidia-smi --query-gpu=name,memory.total,memory.used --format=csv | tee "$OUT/gpu.txt"
status=0
# 1. case-by-case agreement with the CPU path over 1e4 steps (1e-9 of the response)
$PY benchmarks/gpu_compare.py --arch cpu --out "$OUT/cpu.npz" 2>&1 | tee "$OUT/compare_cpu.log" || status=1
$PY benchmarks/gpu_compare.py --arch cuda --out "$OUT/cuda.npz" --compare "$OUT/cpu.npz" 2>&1 \
    | tee "$OUT/compare_cuda.log"; [ "${PIPESTATUS[0]}" = 0 ] || status=1
# 2. the CPU tests' references on the GPU: free-vibration frequencies vs modal, energy conservation,
#    Mattiasson dynamic relaxation, free decay, LCO vs the frequency domain on small_suspension
$PY -m pytest -q -n 0 -p benchmarks.gpu_pytest_arch tests/time/test_explicit_frequencies.py \
    tests/time/test_explicit_solver.py tests/time/test_explicit_damping.py tests/time/test_self_excited.py \
    -k "frequenc or energy or mattiasson or decay or lco or growth" 2>&1 | tee "$OUT/pytest_cuda.log" \
    ; [ "${PIPESTATUS[0]}" = 0 ] || status=1
# 3. throughput on paper_1650m with the lag-state plug-in, C = 64 .. 4096 (and the CPU of the same machine)
$PY benchmarks/explicit_throughput.py --arch cuda --lanes 1 --cases 64 256 1024 4096 --repeat 2 \
    --opensees-steps 0 --json "$OUT/throughput_cuda.json" 2>&1 | tee "$OUT/throughput_cuda.log" || status=1
$PY benchmarks/explicit_throughput.py --arch cpu --cases 8 16 64 --repeat 2 --opensees-steps 0 \
    --json "$OUT/throughput_cpu.json" 2>&1 | tee "$OUT/throughput_cpu.log" || status=1
echo "gpu_check status $status (outputs in $OUT)"
exit $status
