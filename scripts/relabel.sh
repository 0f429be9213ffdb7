#!/usr/bin/env bash
# The robust-label campaign over the reference dataset's packs (docs/robust.md): every
# unit's successes and the failures near them pushed in 8 worlds of the gap's prior.
#
#   [WORKERS=N] [UNITS=50] bash scripts/relabel.sh
#
# Each round labels UNITS more units (packs of 25 written atomically; a stopped round
# loses at most one pack) and commits data/robust alone, so the next session, on any
# machine, resumes from the repository. Run it from the repository root, in the
# background, with its log in a file:
#
#   nohup bash scripts/relabel.sh > runs/relabel.log 2>&1 &
set -euo pipefail
UNITS="${UNITS:-50}"
mkdir -p data/robust runs
while :; do
    out=$(dexnoma dataset relabel data/reference --out data/robust --worlds 8 \
        --max-units "$UNITS" --workers "${WORKERS:-1}" --json)
    echo "$(date -u +%H:%M) $out"
    git add data/robust && git commit -q -m "robust labels: $(python3 -c "import json,sys;d=json.loads(sys.argv[1]);print(d['units'],'units,',d['poses'],'poses,',d['robust'],'robust;',d['remaining_units'],'to go')" "$out")" -- data/robust || true
    python3 -c "import json,sys;sys.exit(0 if json.loads(sys.argv[1])['remaining_units'] > 0 else 1)" "$out" || break
done
