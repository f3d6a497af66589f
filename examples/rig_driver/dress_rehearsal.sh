#!/usr/bin/env bash
# The dress rehearsal of issue 32, end to end through the README's commands:
#   excite (two bags, the driver in the plant's place) -> identify (the structure the data
#   support, and the structure-wrong fit for the verdict) -> validate (Table 1 measured on the
#   driver against Table 1 predicted on the identified set, the same seeds).
# Usage: examples/rig_driver/dress_rehearsal.sh TRUTH.yaml OUT_DIR [RUNS] [-- VALIDATE_ARGS...]
# e.g.   examples/rig_driver/dress_rehearsal.sh examples/rig_driver/lighter.yaml results/lighter 10
set -euo pipefail
cd "$(dirname "$0")/../.."
TRUTH=$1 OUT=$2 RUNS=${3:-10}
shift $(( $# < 3 ? $# : 3 )); [ "${1:-}" = "--" ] && shift
HS=ros_ws/.venv/bin/heli-sil
DRV="ros_ws/.venv/bin/python examples/rig_driver/actuated_rig_driver.py --truth $TRUTH"
mkdir -p "$OUT"
for seed in 1 2 3; do  # two to fit, one held out
  [ -d "$OUT/excite$seed" ] || $HS excite --seed $seed --bag "$OUT/excite$seed" --plant-cmd "$DRV" \
      > "$OUT/excite$seed.log" 2>&1 &
done
wait
time $HS identify "$OUT/excite1" "$OUT/excite2" --holdout "$OUT/excite3" --scenario excite \
    --out "$OUT/rig.yaml" --report "$OUT/report" | tee "$OUT/identify.log"
$HS identify "$OUT/excite1" "$OUT/excite2" --scenario excite --structure paper \
    --no-output-error | grep -E "verdict" | tee "$OUT/identify_paper_structure.log" || true
$HS validate --plant-cmd "$DRV" --parameter-set "$OUT/rig.yaml" --runs "$RUNS" --jobs 2 \
    --out "$OUT/validate" "$@" | tee "$OUT/validate.log"
