#!/usr/bin/env bash
# The quality runs of docs/benchmarks.md on NeRF-synthetic lego (400 px):
# splat 30k iterations scored at 1k/7k/30k, NeRF 30k steps scored at
# 500/2k/10k/30k, each in one run (--eval-at), on the device PX_DEVICE picks.
# Hours on lavapipe; minutes on a GPU.
#   usage: scripts/quality.sh OUT [splat|nerf|all]
#   env:   PARALLAX (default build/parallax), PX_DATA (default ../shared/data),
#          SPLAT_ITERS (30000), SPLAT_ARGS (default: MCMC with 100k Gaussians), NERF_STEPS (30000),
#          NERF_EVAL_IMAGES (default 100: the whole val split)
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 1 ] || { echo "usage: scripts/quality.sh OUT [splat|nerf|all]" >&2; exit 2; }
out=$1 what=${2:-all}
P=${PARALLAX:-build/parallax}
data=${PX_DATA:-../shared/data}/nerf/lego-400
[ -f "$data/transforms_train.json" ] || { echo "quality.sh: $data/transforms_train.json: not found (set PX_DATA)" >&2; exit 2; }
mkdir -p "$out"
# The anchors' points that fit in N: "500,2000,10000,30000" for N = 30000.
points() { for s in $1; do [ "$s" -lt "$2" ] && printf '%s,' "$s"; done; printf '%s' "$2"; }
"$P" info >"$out/device.txt"
if [ "$what" = splat ] || [ "$what" = all ]; then
  iters=${SPLAT_ITERS:-30000}
  # shellcheck disable=SC2086  # SPLAT_ARGS is a list of options
  "$P" splat train --data "$data" --out "$out/splat" --iters "$iters" --white-bg --checkpoint-every 1000 \
    --eval-at "$(points "1000 7000" "$iters")" --eval ${SPLAT_ARGS:---mcmc --max-gaussians 100000} 2>"$out/splat.log"
fi
if [ "$what" = nerf ] || [ "$what" = all ]; then
  steps=${NERF_STEPS:-30000}
  "$P" nerf train --data "$data" --out "$out/nerf" --steps "$steps" --checkpoint-every 1000 --eval \
    --eval-at "$(points "500 2000 10000" "$steps")" --eval-images "${NERF_EVAL_IMAGES:-100}" 2>"$out/nerf.log"
fi
# One line per score, from the metrics.json files.
python3 - "$out" <<'PY'
import json, os, sys
for name, key in (("splat", "iteration"), ("nerf", "step")):
    f = os.path.join(sys.argv[1], name, "metrics.json")
    if not os.path.exists(f):
        continue
    for e in json.load(open(f)).get("evaluations", []):
        print(f"{name} {key} {e[key]}: PSNR {e['psnr']:.2f} dB, SSIM {e['ssim']:.4f}, "
              f"{e['train_seconds']:.0f} s of training")
PY
