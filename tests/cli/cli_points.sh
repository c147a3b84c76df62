#!/bin/sh
# End-to-end `parallax points`: good runs succeed, bad input exits 2 with one
# line on stderr and leaves no output file. Args: PARALLAX DATA_DIR
set -u
P=$1
D=$2/points
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
bad() {  # bad EXPECTED_TEXT ARGS...
  want=$1; shift
  "$P" "$@" > "$T/out" 2> "$T/err"; rc=$?
  [ $rc -eq 2 ] || fail "exit $rc (want 2): $*"
  [ "$(wc -l < "$T/err")" -eq 1 ] || fail "stderr is not one line: $*: $(cat "$T/err")"
  grep -q -- "$want" "$T/err" || fail "stderr lacks '$want': $(cat "$T/err")"
}
if [ ! -d "$D" ]; then echo "SKIP: $D absent"; exit 77; fi
"$P" -q points convert "$D/pcl/bun0.pcd" "$T/a.ply" || fail convert
"$P" points info "$T/a.ply" --json | grep -q '"points": 397' || fail "info count"
"$P" -q points filter "$D/lidar-pair/source.ply" "$T/f.pcd" --voxel 0.25 --sor 20,2 --encoding compressed || fail filter
"$P" points info "$T/f.pcd" --json | grep -q '"format": "pcd"' || fail "filter output"
"$P" -q points normals "$T/f.pcd" "$T/n.ply" --knn 20 --radius 1 --orient consistent || fail normals
"$P" points register "$D/lidar-pair/source.ply" "$D/lidar-pair/target.ply" --method p2plane --voxel 0.25 --out "$T/T.txt" --json > "$T/r.json" || fail register
grep -q '"fitness": 0.9' "$T/r.json" || fail "register fitness"
[ "$(wc -w < "$T/T.txt")" -eq 16 ] || fail "transform file"
bad "CRC-32C mismatch" points info "$D/e57/bad-crc.e57"
bad "cannot open" points info "$T/missing.ply"
bad "unknown point-cloud extension" points convert "$T/a.ply" "$T/a.xyz"
bad "--sor" points filter "$T/a.ply" "$T/b.ply" --sor 5
[ ! -e "$T/b.ply" ] || fail "bad filter left an output"
bad "--method" points register "$T/a.ply" "$T/a.ply" --method nope
bad "--orient" points normals "$T/a.ply" "$T/c.ply" --orient sideways
head -c 300 "$D/las/simple.las" > "$T/cut.las"
bad "truncated" points info "$T/cut.las"
echo "points CLI: ok"
