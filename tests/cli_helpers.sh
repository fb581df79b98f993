# Sourced by the command-line test scripts: a scratch directory, pass/fail counting and the
# check that a bad input gives exit status 2 and exactly one line on stderr.
# Needs $bin (the fractal-ed binary) set by the caller.
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
failures=0
pass() { echo "ok: $1"; }
fail() { echo "FAIL: $1"; failures=$((failures + 1)); }

expect_error() {
  local what=$1; shift
  "$bin" "$@" > /dev/null 2> "$work/err"
  local status=$?
  local lines
  lines=$(wc -l < "$work/err")
  if [ "$status" -eq 2 ] && [ "$lines" -eq 1 ]; then
    pass "$what: $(cat "$work/err")"
  else
    fail "$what: status $status, $lines lines: $(cat "$work/err")"
  fi
}
