#!/usr/bin/env bash
# The dress rehearsal of issue 32, end to end through the README's commands:
#   excite (FIT bags to fit, default 2, and one held out; the driver in the plant's place) -> identify (the structure the data
#   support, and the structure-wrong fit for the verdict) -> validate (Table 1 measured on the
#   driver against Table 1 predicted on the identified set, the same seeds).
# Usage: examples/rig_driver/dress_rehearsal.sh TRUTH.yaml OUT_DIR [RUNS] [-- VALIDATE_ARGS...]
# e.g.   FIT=4 examples/rig_driver/dress_rehearsal.sh examples/rig_driver/lighter.yaml results/lighter 10
set -euo pipefail
cd "$(dirname "$0")/../.."
TRUTH=$1 OUT=$2 RUNS=${3:-10} FIT=${FIT:-2}
shift $(( $# < 3 ? $# : 3 )); [ "${1:-}" = "--" ] && shift
HS=ros_ws/.venv/bin/heli-sil
DRV="ros_ws/.venv/bin/python examples/rig_driver/actuated_rig_driver.py --truth $TRUTH"
mkdir -p "$OUT"
HELD=$((FIT + 1))
for seed in $(seq 1 "$HELD"); do  # FIT to fit, the last held out
  [ -d "$OUT/excite$seed" ] || $HS excite --seed $seed --bag "$OUT/excite$seed" --plant-cmd "$DRV" \
      > "$OUT/excite$seed.log" 2>&1 &
done
wait
FITTED=$(for seed in $(seq 1 "$FIT"); do echo "$OUT/excite$seed"; done)
# shellcheck disable=SC2086  # one bag per word
time $HS identify $FITTED --holdout "$OUT/excite$HELD" --scenario excite \
    --out "$OUT/rig.yaml" --report "$OUT/report" | tee "$OUT/identify.log"
# shellcheck disable=SC2086
$HS identify $FITTED --scenario excite --structure paper \
    --no-output-error | grep -E "verdict" | tee "$OUT/identify_paper_structure.log" || true
$HS validate --plant-cmd "$DRV" --parameter-set "$OUT/rig.yaml" --runs "$RUNS" --jobs 2 \
    --out "$OUT/validate" "$@" | tee "$OUT/validate.log"
