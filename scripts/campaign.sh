#!/usr/bin/env bash
# A dataset campaign that spans sessions: the reference push dataset or the grasp dataset.
#
#   [WORKERS=N] bash scripts/campaign.sh reference|grasp [MINUTES_BETWEEN_COMMITS]
#
# Resumes from the packs committed in the recipe's packs folder (units in them are not
# rerun), runs the rest of the recipe with every core (or WORKERS), and every N minutes
# (default 10) packs the finished shards and commits them, so that a session that ends
# mid-run loses at most N minutes of work. Run it from the repository root, in the
# background, with its log in a file:
#
#   nohup bash scripts/campaign.sh grasp > runs/grasp_campaign.log 2>&1 &
#
# Both recipes list the same objects with the same seed, so their train/val/test splits
# are the same objects (docs/dataset.md): a grasp model never trains on a push test object.
set -euo pipefail
RECIPE="${1:?usage: bash scripts/campaign.sh reference|grasp [MINUTES]}"
EVERY_MIN="${2:-10}"
OBJECTS="../shared/objects/contactdb,../shared/objects/kit,../shared/objects/dexnet_adversarial,procedural:300:5,../shared/objects/pybullet_random"
case "$RECIPE" in
    reference)  # docs/dataset.md, "The reference dataset, v5"
        OUT=datasets/reference PACKS=data/reference
        ARGS=(--directions 4 --poses 32 --iters 200 --schedule compressed --ff spread) ;;
    grasp)  # docs/sim.md: 1000 Table IV steps, DexGraspBench's test
        OUT=datasets/grasps PACKS=data/grasps
        ARGS=(--task grasp --protocol dexgraspbench --directions 1 --poses 32 --iters 1000
              --schedule table4) ;;
    *) echo "campaign: unknown recipe '$RECIPE' (reference or grasp)" >&2; exit 2 ;;
esac
mkdir -p "$PACKS" runs

commit_packs() {
    dexnoma dataset pack "$OUT" --into "$PACKS" --json || return 0
    git add "$PACKS" && git commit -q -m "$RECIPE dataset: packs as of $(date -u +%H:%M) UTC ($(python3 -c "import json;t=json.load(open('$PACKS/manifest.json'))['totals'];print(t['units'],'units,',t['successful_poses'],'successful poses')"))" -- "$PACKS" || true
}

dexnoma generate --objects "$OBJECTS" --out "$OUT" "${ARGS[@]}" --seed 5 --packs "$PACKS" \
    ${WORKERS:+--workers "$WORKERS"} --json &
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
