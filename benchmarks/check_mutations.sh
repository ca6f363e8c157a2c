#!/usr/bin/env bash
# Each formula change a user would read must fail a test under tests/core (issue 21).
# ``bash benchmarks/check_mutations.sh``: applies each mutation in turn to the working tree, runs
# the tests that pin it, prints "caught by TEST" or "NOT CAUGHT", and restores the file.
set -u
cd "$(dirname "$0")/.."
status=0
mutate() {  # name file old new
  local saved; saved=$(mktemp)
  cp "$2" "$saved"
  python - "$2" "$3" "$4" <<'PY'
import sys
path, old, new = sys.argv[1:]
text = open(path).read()
assert old in text, f"{path}: {old!r} not found"
open(path, "w").write(text.replace(old, new, 1))
PY
  local out; out=$(python -m pytest -q -p no:cacheprovider -x tests/core 2>&1)
  cp "$saved" "$2"; rm -f "$saved"
  local failed; failed=$(grep -m1 '^FAILED' <<<"$out" | cut -d' ' -f2)
  if [ -n "$failed" ]; then echo "$1: caught by $failed"; else echo "$1: NOT CAUGHT"; status=1; fi
}
mutate "Std computed as RMS" calib_core/analysis/metrics.py '"mean_abs": float(a.mean())' '"mean_abs": float(np.sqrt(np.mean(e ** 2)))'
mutate "Max as the 95th percentile" calib_core/analysis/metrics.py '"max": float(a.max())' '"max": float(np.percentile(a, 95))'
mutate "em's out-of-fold fits on all training rows" calib_core/methods/em.py '            w_fold[fold] = 0.0
' '            pass
'
exit $status
