#!/bin/bash
# The viewer's window under Xvfb on lavapipe: a trained splat model's
# screenshot (drawn in the window, read back from the swapchain image)
# against `splat render` of the same camera (PSNR > 40 dB), and a NeRF's
# against `nerf render`; a known cloud's
# points at their exact pixels; --frames closes cleanly with no validation
# errors; real input (xdotool) orbits, saves the camera, resizes and
# closes; `splat train --view` updates the window and trains the same model;
# bad input (unreadable file, no display) exits 2 with one line.
# Skips (77) only where Xvfb cannot start.
# usage: cli_view.sh PARALLAX
set -u
P=$(realpath "$1")
T=$(mktemp -d)
XPID=""
VPID=""
trap '[ -n "$VPID" ] && kill $VPID 2>/dev/null; [ -n "$XPID" ] && kill $XPID 2>/dev/null; rm -rf "$T"' EXIT
. "$(dirname "$0")/cli_lib.sh"

# Bad input first: no display needed for these.
bad view "$T/missing.ply" --screenshot "$T/x.png"
grep -q "missing.ply" "$T/err" || fail "unreadable file: $(cat "$T/err")"
[ ! -e "$T/x.png" ] || fail "unreadable file: a screenshot was written"
printf 'ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n' \
  >"$T/one.ply"
DISPLAY= WAYLAND_DISPLAY= bad view "$T/one.ply" --screenshot "$T/x.png"
grep -q "no display" "$T/err" || fail "no display: $(cat "$T/err")"
[ ! -e "$T/x.png" ] || fail "no display: a screenshot was written"

command -v Xvfb >/dev/null || { echo "SKIP: Xvfb not installed"; exit 77; }
for n in $(seq 90 140); do
  [ -e /tmp/.X$n-lock ] && continue
  # -noreset: the server does not regenerate when a client exits, which refuses the next one for a moment.
  Xvfb :$n -screen 0 1024x768x24 -nolisten tcp -noreset >"$T/xvfb.log" 2>&1 &
  XPID=$!
  for _ in $(seq 50); do
    [ -e /tmp/.X11-unix/X$n ] && break
    kill -0 $XPID 2>/dev/null || break
    sleep 0.1
  done
  if kill -0 $XPID 2>/dev/null && [ -e /tmp/.X11-unix/X$n ]; then export DISPLAY=:$n; break; fi
  XPID=""
done
[ -n "$XPID" ] || { echo "SKIP: Xvfb cannot start: $(tail -n 2 "$T/xvfb.log")"; exit 77; }

# A small trained model and a camera of its val split.
"$P" -q scene render object_orbit --out "$T/data" --width 48 --height 40 --views 6 --split 60/40/0 --points 800 \
  --supersample 1 >/dev/null || fail "scene render"
"$P" -q splat train --data "$T/data" --out "$T/splat" --iters 30 --init-points 800 >/dev/null || fail "splat train"
M="$T/splat/point_cloud.ply"
python3 - "$T/data/transforms_val.json" "$T/cam.json" <<'PY' || fail "camera file"
import json, sys
j = json.load(open(sys.argv[1]))
j["frames"] = j["frames"][:1]
json.dump(j, open(sys.argv[2], "w"))
PY
"$P" -q splat render --model "$M" --cameras "$T/cam.json" --out "$T/off" --width 160 --height 120 >/dev/null \
  || fail "splat render"
mkdir -p "$T/win"
"$P" -q view "$M" --camera "$T/cam.json" --width 160 --height 120 --no-panel --screenshot "$T/win/r_000.png" \
  >"$T/v.out" 2>"$T/v.err" || fail "view --screenshot: $(cat "$T/v.err")"
grep -qi "validation" "$T/v.err" && fail "validation messages: $(cat "$T/v.err")"
name=$(ls "$T/off")
[ "$name" = r_000.png ] || mv "$T/win/r_000.png" "$T/win/$name"
"$P" -q eval images --pred "$T/win" --gt "$T/off" --json >"$T/e.json" || fail "eval images"
python3 - "$T/e.json" <<'PY' || fail "screenshot against splat render: $(cat "$T/e.json")"
import json, sys
j = json.load(open(sys.argv[1]))
p = j["mean"]["psnr"]
p = float("inf") if p is None else p  # identical images: JSON has no infinity
assert p > 40, p
print("view screenshot vs splat render: PSNR", p)
PY

# A NeRF layer: the viewer's screenshot against `nerf render` (over white) of
# the same camera. Small: an untrained model marches its whole grid.
"$P" -q nerf train --data "$T/data" --out "$T/nerf" --steps 2 --target-samples 2048 --log2-table 12 >/dev/null \
  || fail "nerf train"
"$P" -q nerf render --model "$T/nerf/model.pxnerf" --cameras "$T/cam.json" --out "$T/noff" --width 48 \
  --height 40 >/dev/null || fail "nerf render"
mkdir -p "$T/nwin"
"$P" -q view "$T/nerf/model.pxnerf" --camera "$T/cam.json" --width 48 --height 40 --background 1,1,1 \
  --no-panel --screenshot "$T/nwin/$(ls "$T/noff")" >/dev/null 2>"$T/n.err" || fail "view nerf: $(cat "$T/n.err")"
grep -qi "validation" "$T/n.err" && fail "view nerf: $(cat "$T/n.err")"
"$P" -q eval images --pred "$T/nwin" --gt "$T/noff" --json >"$T/ne.json" || fail "eval images (nerf)"
python3 - "$T/ne.json" <<'PY' || fail "NeRF screenshot against nerf render: $(cat "$T/ne.json")"
import json, sys
p = json.load(open(sys.argv[1]))["mean"]["psnr"]
p = float("inf") if p is None else p
assert p > 40, p
print("view NeRF screenshot vs nerf render: PSNR", p)
PY

# A known cloud: points at pixel centres of a known camera, coloured; the
# screenshot must light exactly those pixels.
python3 - "$T" <<'PY' || fail "cloud files"
import json, math, sys
T = sys.argv[1]
W, H, f = 96, 64, 80.0
# Camera at the origin looking down +z in OpenCV axes: c2w (OpenGL) = diag(1, -1, -1).
cam = {"w": W, "h": H, "fl_x": f, "fl_y": f, "cx": W / 2, "cy": H / 2,
       "camera_angle_x": 2 * math.atan(W / (2 * f)),
       "frames": [{"file_path": "view", "transform_matrix": [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]}]}
json.dump(cam, open(T + "/cloud_cam.json", "w"))
pts, want = [], []
for k in range(20):
    px, py, z = 4 + 4 * k, 3 + 3 * k % 57, 2 + 0.25 * k
    pts.append(((px + 0.5 - W / 2) / f * z, (py + 0.5 - H / 2) / f * z, z, 255, 40 + 10 * k, 7))
    want.append((px, py, 255, 40 + 10 * k, 7))
with open(T + "/cloud.ply", "w") as o:
    o.write("ply\nformat ascii 1.0\nelement vertex %d\n" % len(pts))
    o.write("".join("property float %s\n" % a for a in "xyz"))
    o.write("".join("property uchar %s\n" % a for a in ("red", "green", "blue")))
    o.write("end_header\n")
    for p in pts:
        o.write("%.9g %.9g %.9g %d %d %d\n" % p)
json.dump(want, open(T + "/want.json", "w"))
PY
"$P" -q view "$T/cloud.ply" --camera "$T/cloud_cam.json" --no-panel --screenshot "$T/cloud.png" \
  >/dev/null 2>"$T/c.err" || fail "view cloud: $(cat "$T/c.err")"
python3 - "$T/cloud.png" "$T/want.json" <<'PY' || fail "cloud pixels"
import json, struct, sys, zlib
def read_png(path):
    b = open(path, "rb").read()
    assert b[:8] == b"\x89PNG\r\n\x1a\n"
    i, idat = 8, b""
    while i < len(b):
        n, t = struct.unpack(">I4s", b[i:i + 8])
        d = b[i + 8:i + 8 + n]
        if t == b"IHDR": w, h, depth, ctype = struct.unpack(">IIBB", d[:10])
        if t == b"IDAT": idat += d
        i += 12 + n
    assert depth == 8 and ctype in (2, 6)
    c = 3 if ctype == 2 else 4
    raw, rows, prev = zlib.decompress(idat), [], bytearray(w * c)
    for y in range(h):
        ft, line = raw[y * (w * c + 1)], bytearray(raw[y * (w * c + 1) + 1:(y + 1) * (w * c + 1)])
        for x in range(len(line)):
            a = line[x - c] if x >= c else 0
            up, ul = prev[x], prev[x - c] if x >= c else 0
            if ft == 1: line[x] = (line[x] + a) & 255
            elif ft == 2: line[x] = (line[x] + up) & 255
            elif ft == 3: line[x] = (line[x] + (a + up) // 2) & 255
            elif ft == 4:
                p = a + up - ul; pa, pb, pc = abs(p - a), abs(p - up), abs(p - ul)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else up if pb <= pc else ul)) & 255
        rows.append(line); prev = line
    return w, h, c, rows
w, h, c, rows = read_png(sys.argv[1])
want = {(x, y): (r, g, b) for x, y, r, g, b in json.load(open(sys.argv[2]))}
assert (w, h) == (96, 64), (w, h)
lit = {(x, y): tuple(rows[y][x * c:x * c + 3]) for y in range(h) for x in range(w) if any(rows[y][x * c:x * c + 3])}
assert lit == want, (sorted(set(lit) ^ set(want))[:10], [(k, lit.get(k), want.get(k)) for k in list(want)[:3]])
print("cloud: %d points at their exact pixels" % len(want))
PY

# The panel draws and the window closes by itself after --frames, cleanly.
"$P" view "$M" "$T/cloud.ply" "$T/data/transforms_train.json" --width 200 --height 150 --frames 4 \
  >/dev/null 2>"$T/f.err" || fail "view --frames: $(cat "$T/f.err")"
grep -qi "validation\|error" "$T/f.err" && fail "view --frames: $(cat "$T/f.err")"
# Real input through X (xdotool, where installed): C saves the camera, a
# 60-pixel left drag orbits 60 * 0.005 rad about the up axis (z) at the same
# height, K records a camera path that splat render replays, a resize reaches the swapchain (F12's screenshot has the new size),
# and Escape closes the window with exit 0.
if command -v xdotool >/dev/null; then
  wait_file() { for _ in $(seq 100); do [ -s "$1" ] && return 0; sleep 0.1; done; return 1; }
  (cd "$T" && exec "$P" view "$M" --width 200 --height 150 --no-panel --save-camera "$T/saved.json" \
    --save-path "$T/path.json") \
    >"$T/i.out" 2>"$T/i.err" &
  VPID=$!
  WID=""
  for _ in $(seq 100); do
    WID=$(xdotool search --name "parallax view" 2>/dev/null | head -n 1)
    [ -n "$WID" ] && break
    sleep 0.1
  done
  [ -n "$WID" ] || fail "xdotool: no viewer window: $(cat "$T/i.err")"
  sleep 0.5
  xdotool mousemove --window "$WID" 60 70 && xdotool key c
  wait_file "$T/saved.json" || fail "xdotool: C saved no camera: $(cat "$T/i.err")"
  mv "$T/saved.json" "$T/saved0.json"
  xdotool mousedown 1 && sleep 0.2 && xdotool mousemove --window "$WID" 120 70 && sleep 0.2 && xdotool mouseup 1
  sleep 0.2
  xdotool key c
  wait_file "$T/saved.json" || fail "xdotool: no second camera"
  python3 - "$T/saved0.json" "$T/saved.json" <<'PY' || fail "xdotool: orbit"
import json, math, sys
def pose(p):
    m = json.load(open(p))["frames"][0]["transform_matrix"]
    fwd = [-m[r][2] for r in range(3)]  # OpenGL camera looks down -z
    return math.atan2(fwd[1], fwd[0]), m[2][3]
(y0, z0), (y1, z1) = pose(sys.argv[1]), pose(sys.argv[2])
d = (y1 - y0 + math.pi) % (2 * math.pi) - math.pi
assert abs(abs(d) - 0.3) < 0.01, d
assert abs(z1 - z0) < 1e-4, (z0, z1)
print("xdotool: a 60 px drag turned the view by %.4f rad" % abs(d))
PY
  # A camera path: K twice, a scroll between; splat render replays it.
  xdotool key k && sleep 0.3 && xdotool click 4 && sleep 0.3 && xdotool key k
  for _ in $(seq 50); do grep -q view_001 "$T/path.json" 2>/dev/null && break; sleep 0.1; done
  "$P" -q splat render --model "$M" --cameras "$T/path.json" --out "$T/replay" >/dev/null || fail "replay the path"
  [ "$(ls "$T/replay")" = "$(printf 'view_000.png\nview_001.png')" ] || fail "replay: $(ls "$T/replay")"
  xdotool windowsize "$WID" 240 180 && sleep 0.5 && xdotool mousemove --window "$WID" 50 50 && xdotool key F12
  wait_file "$T/parallax-view-1.png" || fail "xdotool: F12 saved no screenshot: $(cat "$T/i.err")"
  python3 - "$T/parallax-view-1.png" <<'PY' || fail "xdotool: resize"
import struct, sys
w, h = struct.unpack(">II", open(sys.argv[1], "rb").read()[16:24])
assert (w, h) == (240, 180), (w, h)
PY
  xdotool key Escape
  wait $VPID || fail "xdotool: Escape: exit $?: $(cat "$T/i.err")"
  VPID=""
  grep -qi "validation\|error" "$T/i.err" && fail "xdotool session: $(cat "$T/i.err")"
else
  echo "note: xdotool not installed: real input events not tested"
fi

# Live training: the window updates every 4 iterations and the model is the
# one trained without it (deterministic mode).
"$P" -q splat train --data "$T/data" --out "$T/plain" --iters 12 --init-points 800 --deterministic >/dev/null \
  || fail "splat train"
"$P" -q splat train --data "$T/data" --out "$T/live" --iters 12 --init-points 800 --deterministic --view \
  --view-every 4 >/dev/null 2>"$T/lv.err" || fail "splat train --view: $(cat "$T/lv.err")"
grep -q "^view: 3 updates" "$T/lv.err" || fail "splat train --view: expected 3 updates: $(cat "$T/lv.err")"
grep -qi "validation" "$T/lv.err" && fail "splat train --view: $(cat "$T/lv.err")"
cmp -s "$T/plain/point_cloud.ply" "$T/live/point_cloud.ply" || fail "splat train --view changed the model"
DISPLAY= WAYLAND_DISPLAY= bad splat train --data "$T/data" --out "$T/nodisp" --iters 2 --init-points 100 --view
[ ! -e "$T/nodisp" ] || fail "splat train --view without a display left output"
echo "cli_view: ok"
