#!/bin/bash
# End to end on the chessboard set: calib mono/stereo --json, stereo rectify,
# and bad input (exit 2, one line on stderr). usage: cli_calib.sh PARALLAX DATA
set -u
P=$1
D=${PX_DATA:-$2}/stereo/calib-chessboard  # $PX_DATA overrides, as in the C++ tests
[ -d "$D" ] || { echo "SKIP: $D is absent"; exit 77; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
. "$(dirname "$0")/cli_lib.sh"
"$P" -q calib mono --images "$D/left*.jpg" --board 9x6 --square 1 --out "$T/mono.json" --json >"$T/m.json" || fail "calib mono"
python3 -c "import json,sys; j=json.load(open(sys.argv[1])); assert j['rms']<0.1575 and len(j['views'])>=24, j['rms']" "$T/m.json" || fail "calib mono --json"
"$P" -q calib stereo --left "$D/left*.jpg" --right "$D/right*.jpg" --board 9x6 --out "$T/st.json" --json >"$T/s.json" 2>"$T/s.err" || fail "calib stereo"
# This set's "right" camera sits left of its "left" one: the run says so.
grep -q "T.x = +.* > 0" "$T/s.err" || fail "calib stereo: no warning for T.x > 0: $(cat "$T/s.err")"
python3 -c "import json,sys; j=json.load(open(sys.argv[1])); assert j['rms']<0.189 and j['rectified_row_error']<0.134, j['rms']" "$T/s.json" || fail "calib stereo --json"
"$P" -q stereo rectify --calib "$T/st.json" --left "$D/left01.jpg" --right "$D/right01.jpg" --out "$T/rect" >/dev/null || fail "stereo rectify"
[ -s "$T/rect/pair_lines.png" ] || fail "no pair_lines.png"
# Its disparities are negative: --max-disp 0 is accepted, and depth and points lie in front of the camera.
"$P" -q stereo match --left "$T/rect/left_rect.png" --right "$T/rect/right_rect.png" --out "$T/neg" --min-disp -48 \
  --max-disp 0 --calib "$T/st.json" >/dev/null || fail "stereo match, negative disparities"
python3 - "$T/neg/points.ply" <<'PY' || fail "negative-disparity points are not in front of the camera"
import re, struct, sys
b = open(sys.argv[1], "rb").read()
n, h = int(re.search(rb"element vertex (\d+)", b).group(1)), b.index(b"end_header\n") + 11
z = [struct.unpack_from("<f", b, h + 15 * i + 8)[0] for i in range(n)]
assert n > 100000 and min(z) > 0, (n, min(z) if z else None)
PY
bad calib mono --images "$D/none*.jpg" --out "$T/x.json"
bad calib mono --images "$D/left*.jpg" --board 9by6 --out "$T/x.json"
bad calib mono --images "$D/left0[1-2].jpg" --out "$T/x.json"
bad calib stereo --left "$D/left0*.jpg" --right "$D/right*.jpg" --out "$T/x.json"
echo '{"format": "parallax-calibration", "left": {"width": 640}}' >"$T/bad.json"
bad stereo rectify --calib "$T/bad.json" --left "$D/left01.jpg" --right "$D/right01.jpg" --out "$T/r"
[ ! -e "$T/x.json" ] || fail "a failed run left x.json behind"
echo "cli_calib: ok"
