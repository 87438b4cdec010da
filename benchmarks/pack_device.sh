#!/usr/bin/env bash
# Packs the GPU machine's packages with ../shared/device/pack.sh, in parts small enough to travel beside this
# repository's tracked files (one `run` carries at most 64 MiB: the tracked tree plus the part it names).
#
#   bash benchmarks/pack_device.sh          # from the project root; then p0, p1, ... one `run` each
#
# pack.sh takes whole MiB per part and names at most ten parts (part0..part9); with the tracked tree at ~50 MB a
# 16 MiB part is too big for one call and 10 parts of the ~174 MB bundle are not enough, so this runs a copy of it
# that takes the part size in KiB and two-digit part names (part00, part01, ...: stage.sh's `cat part*` keeps the
# order). The part size leaves 300 kB for what the tree grows by before the next pack (pack again after a bigger commit).
# With results/ hidden (bash benchmarks/device_slim.sh hide) the tree is ~7 MB and the bundle goes in 4 parts (3 x 55 MB
# and ~3 MB, 2026-12-21); stage the big parts with results/ still hidden, then restore it (the last small part fits
# beside the whole tree).
set -euo pipefail
root=$(git rev-parse --show-toplevel)
cd "$root"
# the tracked files present now (benchmarks/device_slim.sh hide moves most of results/ aside while staging)
tree=$(git ls-files -z | xargs -0 stat -c %s 2>/dev/null | awk '{ s += $1 } END { print s }' || true)
# the size check refused 66.8 MB of files (less than 64 MiB = 67.1 MB) in session 12: take the limit as 64,000,000 bytes
limit=$((64 * 1000 * 1000))
part_k=$(( (limit - tree - 300000) / 1024 ))
if [ "$part_k" -lt 4096 ]; then
  echo "error: the tracked tree is $tree bytes: less than 4 MiB per part would be left; carry less" >&2
  exit 1
fi
script=$(mktemp)
trap 'rm -f "$script"' EXIT
sed -e 's/split -b "${PART_MB}M" -d -a 1/split -b "${PART_SIZE}" -d -a 2/' ../shared/device/pack.sh > "$script"
grep -q 'PART_SIZE' "$script" || { echo "error: ../shared/device/pack.sh changed: its split line was not found" >&2; exit 1; }
echo "tracked tree $tree bytes: parts of ${part_k} KiB" >&2
PART_SIZE="${part_k}K" bash "$script"
