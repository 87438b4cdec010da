#!/usr/bin/env bash
# One GPU call's worth of measurements (after the three-part install of ../shared/device/README.md).
# Usage on the device: bash benchmarks/gpu_session.sh sim|depth|surrogate|tests|big ; results land in $OUT.
set -u
. "$(dirname "$0")/gpu_env.sh"
case "${1:-sim}" in
  sim)
    ITEM_TIMEOUT=200 bash benchmarks/gpu_suite.sh sim96 "sim --n 96 --seconds 5" sim4x96 "sim --n 96 --envs 4 --seconds 5" \
      sim512 "sim --n 512 --seconds 5" sim96newton "sim --n 96 --seconds 5 --solver newton" ;;
  big)
    ITEM_TIMEOUT=280 bash benchmarks/gpu_suite.sh sim1024 "sim --n 1024 --seconds 3" sim2048 "sim --n 2048 --seconds 3" ;;
  depth)
    ITEM_TIMEOUT=150 bash benchmarks/gpu_suite.sh depth96 "depth --scene maze --n 96" depth512 "depth --scene maze --n 512" \
      depth4096 "depth --scene maze --n 4096" ;;
  surrogate)
    ITEM_TIMEOUT=150 bash benchmarks/gpu_suite.sh surr384 "surrogate --n 384" surr4096 "surrogate --n 4096" ;;
  tests)
    timeout 280 python3 -m pytest -q -x tests/kernels tests/test_bridge.py tests/test_sensor.py -k "cuda" 2>&1 | tail -30 | tee "$OUT/gpu_tests.txt" ;;
esac
ls -la "$OUT"
