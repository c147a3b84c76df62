# Shared by the CLI tests (source it after setting P, the parallax binary,
# and T, a scratch folder).
fail() { echo "FAIL: $*"; exit 1; }
# Bad input exits 2 with exactly one error line ("parallax: ..."), the last
# line on stderr (a finished progress bar may precede it without -q).
bad() {
  "$P" "$@" >"$T/out" 2>"$T/err"
  rc=$?
  [ $rc -eq 2 ] || fail "'$*' exited $rc, expected 2"
  [ "$(grep -c '^parallax: ' "$T/err")" -eq 1 ] || fail "'$*': expected one error line: $(cat "$T/err")"
  tail -n 1 "$T/err" | grep -q '^parallax: ' || fail "'$*': the error is not the last line: $(cat "$T/err")"
}
