#!/usr/bin/env bash
# identity.sh BIN OUT: flies a fixed set of bundled scenarios (traced) and `reproduce --quick` with
# the formation binary BIN, then writes OUT/dump.txt (every Parquet row, sorted, wall time dropped)
# and OUT/report.txt. Two binaries are output-identical when their dumps diff empty. Needs pyarrow.
set -u
BIN=$1; OUT=$2
rm -rf "$OUT"; mkdir -p "$OUT"
SC=${SCEN:-$(cd "$(dirname "$0")/../.." && pwd)/experiments/scenarios}
for s in hover s721_baseline_camera s722_fov_camera s723_virtual_structure_ir s724_scenario1 s724_scenario2 s731_lf_camera_2uav s733_vs_ir_2uav; do
  for seed in 3; do
    "$BIN" run "$SC/$s.toml" --seed $seed --trace --out "$OUT/runs/$s-$seed" --quiet || echo "rc=$? $s" >> "$OUT/rc.txt"
  done
done
"$BIN" run "$SC/s724_scenario1.toml" --seed 5 --trace --set steering.mode=virtual_structure --out "$OUT/runs/s724vs" --quiet || echo "rc=$? vs" >> "$OUT/rc.txt"
"$BIN" reproduce --quick --out "$OUT/repro" --jobs 2 > "$OUT/repro.log" 2>&1 || echo "rc=$? repro" >> "$OUT/rc.txt"
python3 "$(dirname "$0")/dump.py" "$OUT" | sort > "$OUT/dump.txt"
# the report minus wall-clock lines
sed -E 's/[0-9]+(\.[0-9]+)? ?(s|ms|min)\b/T/g' "$OUT/repro/report/report.md" > "$OUT/report.txt" 2>/dev/null
wc -l "$OUT/dump.txt"
