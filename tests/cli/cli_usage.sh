#!/bin/bash
# The CLI grammar shared by every command: usage lines say `parallax`, a family
# without its command lists its commands, `parallax help CMD`, global flags
# after the command, a mistyped flag named before a missing required one, and
# every command's --help works.
# usage: cli_usage.sh PARALLAX
set -u
P=$1
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
. "$(dirname "$0")/cli_lib.sh"

"$P" sfm run --help >"$T/h" || fail "sfm run --help"
grep -q '^Usage: parallax sfm run' "$T/h" || fail "usage line: $(head -2 "$T/h")"

# A family without a command: its commands listed, exit 2.
"$P" stereo >"$T/out" 2>"$T/err" && fail "'parallax stereo' exited 0"
[ $? -eq 2 ] || fail "'parallax stereo' exit code"
grep -q 'match' "$T/err" && grep -q 'eval' "$T/err" || fail "'parallax stereo' lists no commands: $(cat "$T/err")"
"$P" >"$T/out" 2>"$T/err" && fail "'parallax' exited 0"
grep -q 'sfm' "$T/err" && grep -q 'splat' "$T/err" || fail "'parallax' lists no families"

# help CMD is the command's --help.
"$P" help sfm run >"$T/h2" || fail "help sfm run"
cmp -s "$T/h" "$T/h2" || fail "help sfm run differs from sfm run --help"
bad help sfm nosuch
grep -q "nosuch" "$T/err" || fail "help of an unknown command does not name it"

# Global flags after the command.
"$P" info -q --device lavapipe --json >"$T/info.json" || fail "global flags after the command"
python3 -c "import json,sys; json.load(open(sys.argv[1]))" "$T/info.json" || fail "info --json"

# An unknown flag is the error, even with a required flag missing.
bad sfm run --images "$T" --no-such-flag
grep -q -- "--no-such-flag" "$T/err" || fail "unknown flag not named: $(cat "$T/err")"
bad sfm nosuch
grep -q "unknown command 'nosuch'" "$T/err" || fail "unknown command: $(cat "$T/err")"

# Every command's --help exits 0 and names the command in its usage line.
n=0
walk() {
  local out
  out=$("$P" "$@" --help) || fail "'$* --help' failed"
  echo "$out" | grep -q "^Usage: parallax $*" || fail "'$* --help': usage line: $(echo "$out" | head -2)"
  n=$((n + 1))
  local subs
  subs=$(echo "$out" | sed -n '/^Subcommands:/,$p' | tail -n +2 | awk 'NF { print $1 }')
  for s in $subs; do walk "$@" "$s"; done
}
for fam in $("$P" --help | sed -n '/^Subcommands:/,$p' | tail -n +2 | awk 'NF { print $1 }'); do
  [ "$fam" = help ] || walk "$fam"
done
[ $n -ge 40 ] || fail "only $n commands walked"
echo "ok: $n commands"
