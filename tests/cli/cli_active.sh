#!/bin/bash
# End to end: sl patterns -> sl decode (GPU) round trip, tof decode, and bad
# input (exit 2 with one line on stderr). usage: cli_active.sh PARALLAX
set -u
P=$1
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
. "$(dirname "$0")/cli_lib.sh"
"$P" -q sl patterns --width 96 --height 8 --period 12 --out "$T/pat" --json >"$T/p.json" || fail "sl patterns"
python3 -c "import json,sys; j=json.load(open(sys.argv[1])); assert j['steps']==4 and j['gray_bits']==4 and len(j['files'])==8" "$T/p.json" || fail "sl patterns --json"
"$P" -q sl decode --phase "$T/pat/phase_*.png" --gray "$T/pat/gray_*.png" --period 12 --out "$T/dec" --json >"$T/d.json" || fail "sl decode"
python3 -c "import json,sys; j=json.load(open(sys.argv[1])); assert j['valid_pixels']==96*8, j" "$T/d.json" || fail "sl decode --json"
[ -s "$T/dec/unwrapped.exr" ] || fail "no unwrapped.exr"
cp "$T/pat/phase_00.png" "$T/q0.png"; cp "$T/pat/phase_01.png" "$T/q1.png"; cp "$T/pat/phase_02.png" "$T/q2.png"; cp "$T/pat/phase_03.png" "$T/q3.png"
"$P" -q tof decode --images "$T/q0.png" "$T/q1.png" "$T/q2.png" "$T/q3.png" --freq 20 --flying --out "$T/tof" --json >"$T/t.json" || fail "tof decode"
python3 -c "import json,sys; j=json.load(open(sys.argv[1])); assert abs(j['range_m']-7.4948)<1e-3, j" "$T/t.json" || fail "tof decode --json"
bad sl patterns --steps 2 --out "$T/x"
bad sl decode --phase "$T/none_*.png" --out "$T/x"
bad sl decode --phase "$T/pat/phase_0[01].png" --out "$T/x"
bad tof decode --images "$T/q0.png" "$T/q1.png" "$T/q2.png" "$T/missing.png" --freq 20 --out "$T/x"
bad tof decode --images "$T/q0.png" "$T/q1.png" "$T/q2.png" "$T/q3.png" --freq -1 --out "$T/x"
echo "cli_active: ok"
