#!/usr/bin/env bash
# The reference dataset campaign (docs/dataset.md, "The reference dataset, v5").
#
#   [WORKERS=N] bash scripts/reference_campaign.sh [MINUTES_BETWEEN_COMMITS]
#
# Resumes from the packs committed in data/reference (units in them are not rerun), runs
# the rest of the recipe with every core (or WORKERS), and every N minutes (default 10) packs the
# finished shards into data/reference and commits them, so that a session that ends
# mid-run loses at most N minutes of work. Run it from the repository root, in the
# background, with its log in a file:
#
#   nohup bash scripts/reference_campaign.sh > runs/campaign.log 2>&1 &
set -euo pipefail
EVERY_MIN="${1:-10}"
OUT=datasets/reference
PACKS=data/reference
OBJECTS="../shared/objects/contactdb,../shared/objects/kit,../shared/objects/dexnet_adversarial,procedural:300:5,../shared/objects/pybullet_random"
mkdir -p "$PACKS" runs

commit_packs() {
    dexnoma dataset pack "$OUT" --into "$PACKS" --json || return 0
    git add "$PACKS" && git commit -q -m "Reference dataset: packs as of $(date -u +%H:%M) UTC ($(python3 -c "import json;t=json.load(open('$PACKS/manifest.json'))['totals'];print(t['units'],'units,',t['successful_poses'],'successful poses')"))" -- "$PACKS" || true
}

dexnoma generate --objects "$OBJECTS" --out "$OUT" --directions 4 --poses 32 --iters 200 \
    --schedule compressed --ff spread --seed 5 --packs "$PACKS" ${WORKERS:+--workers "$WORKERS"} --json &
pid=$!
while kill -0 "$pid" 2>/dev/null; do
    for _ in $(seq "$((EVERY_MIN * 6))"); do
        kill -0 "$pid" 2>/dev/null || break
        sleep 10
    done
    kill -0 "$pid" 2>/dev/null && [ -f "$OUT/config.json" ] && commit_packs
done
wait "$pid" || true
commit_packs
