#!/usr/bin/env bash
# Moves the committed results (checkpoints, plots, metrics: ~53 of the tree's ~57 MB) out of the working tree while
# the GPU machine's packages are staged, so each `run` carries a part of ~55 MB instead of ~6 MB: 4 calls to stage
# instead of ~29. Nothing on the GPU machine reads results/. results/maze/ stays (an experiment may be writing there).
#
#   bash benchmarks/device_slim.sh hide      # before `pack_device.sh` and before staging the parts
#   bash benchmarks/device_slim.sh restore   # right after the last part is staged (and before any commit)
#   bash benchmarks/device_slim.sh status
#
# The files go to ~/.cache/warpswarm-slim/<checkout hash>/ with their paths; restore puts them back and refuses to
# overwrite a file that came back in the meantime.
set -euo pipefail
root=$(git rev-parse --show-toplevel)
cd "$root"
keep=${SLIM_KEEP:-results/maze/}
stash=${XDG_CACHE_HOME:-$HOME/.cache}/warpswarm-slim/$(echo "$root" | sha256sum | cut -c1-12)
case "${1:-status}" in
  hide)
    if [ -s "$stash/manifest" ]; then echo "error: already hidden ($stash/manifest); restore first" >&2; exit 1; fi
    mkdir -p "$stash"
    git ls-files -z results | while IFS= read -r -d '' f; do
      case "$f" in "$keep"*) continue ;; esac
      [ -f "$f" ] || continue
      mkdir -p "$stash/files/$(dirname "$f")" && mv "$f" "$stash/files/$f" && printf '%s\n' "$f" >> "$stash/manifest"
    done
    n=$(wc -l < "$stash/manifest" 2>/dev/null || echo 0)
    echo "hid $n files under $stash; restore with: bash benchmarks/device_slim.sh restore" ;;
  restore)
    if [ ! -s "$stash/manifest" ]; then echo "nothing hidden"; exit 0; fi
    while IFS= read -r f; do
      if [ -e "$f" ]; then echo "error: $f exists again; left $stash/files/$f in place" >&2; exit 1; fi
      mkdir -p "$(dirname "$f")" && mv "$stash/files/$f" "$f"
    done < "$stash/manifest"
    echo "restored $(wc -l < "$stash/manifest") files"
    rm -rf "$stash" ;;
  status)
    if [ -s "$stash/manifest" ]; then echo "hidden: $(wc -l < "$stash/manifest") files under $stash"; else echo "nothing hidden"; fi ;;
  *) echo "usage: bash benchmarks/device_slim.sh hide|restore|status" >&2; exit 2 ;;
esac
