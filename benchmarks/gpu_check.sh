#!/usr/bin/env bash
# The GPU path in one go, on a machine with an NVIDIA GPU and tisearch installed (pip install -e ".[test]"):
# the GPU-marked tests, then the drift, DCT and whole-search benchmarks on the GPU with the CPU beside
# them, the ratios, and the host<->device grid transfers per search step. About 5-8 minutes.
#
#   bash benchmarks/gpu_check.sh 2>&1 | tee gpu_check.log
set -uo pipefail
cd "$(dirname "$0")/.."
export TI_SKIP_VERSION_CHECK=ON TISEARCH_QUIET=1
step() { echo; echo "== $* ($(date -u +%H:%M:%S))"; }

step "device"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>/dev/null || echo "nvidia-smi not found"
python -c "from tisearch import backend; print(backend.init('gpu').label)" || { echo "no GPU backend: stop"; exit 2; }

step "GPU-marked tests (GPU against CPU)"
timeout 300 python -m pytest -q -m gpu tests/test_gpu.py

step "drift: RK4, 48 h, particle-steps per second"
for b in cpu gpu; do
  echo "-- $b"; timeout 120 python benchmarks/bench_drift.py --backend "$b" --precision f32 --tracers 100000,1000000
done

step "DCT round trip (Taichi FFT-based DCT on the GPU, scipy on the CPU)"
for b in cpu gpu; do echo "-- $b"; timeout 60 python benchmarks/bench_dct.py --backend "$b" || true; done

step "whole search: demo, 8 realizations"
for b in cpu gpu; do
  s=$(date +%s.%N)
  timeout 240 python -m tisearch run demo --realizations 8 --no-progress --backend "$b" --out "/tmp/gpu_check_$b" \
    >/dev/null || echo "run failed on $b"
  e=$(date +%s.%N); t=$(python -c "print(f'{$e - $s:.1f}')"); echo "$b: $t s"; eval "t_$b=$t"
done
python -c "print(f'whole-search speed-up gpu/cpu: {${t_cpu:-nan} / ${t_gpu:-nan}:.2f}x')"

step "host<->device grid transfers per search step (device layout)"
timeout 120 python benchmarks/count_copies.py --backend gpu
