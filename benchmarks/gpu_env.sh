# Shared set-up of the lent-GPU scripts (gpu_train.sh, gpu_profile.sh, gpu_nav_worlds.sh), sourced by each after
# the packages are staged in /tmp/site (benchmarks/pack_device.sh here, then one `run` per part): the import path,
# $OUT, this checkout installed into /tmp/site (skipped with NOINSTALL=1, when a concurrent call already did it) and
# the card's name in $OUT/card.txt.
export PYTHONPATH=/tmp/site:${PYTHONPATH:-}
export PYTHONWARNINGS=ignore
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
[ -n "${NOINSTALL:-}" ] || python3 -m pip install -q --no-deps --no-build-isolation --no-index --upgrade \
  --target /tmp/site . > "$OUT/install.log" 2>&1 || tail -3 "$OUT/install.log"
nvidia-smi --query-gpu=name --format=csv,noheader > "$OUT/card.txt" 2>&1; cat "$OUT/card.txt"
