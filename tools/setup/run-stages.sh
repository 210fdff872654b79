#!/usr/bin/env bash
# run-stages.sh NAME COMMAND [NAME COMMAND ...]: run each COMMAND (a shell command line) in order and
# stop at the first that fails; at the end, passed or failed, print one line per stage with its
# wall time, so that a slow stage shows in every log (make test).
set -uo pipefail
names=() ms=() rc=0 failed=
now_ms() { echo $(( $(date +%s%N) / 1000000 )); }
total_start=$(now_ms)
while [[ $# -ge 2 ]]; do
  name=$1 cmd=$2; shift 2
  start=$(now_ms)
  bash -eo pipefail -c "$cmd"; rc=$?
  names+=("$name"); ms+=($(( $(now_ms) - start )))
  if [[ $rc -ne 0 ]]; then failed=$name; break; fi
done
names+=("total"); ms+=($(( $(now_ms) - total_start )))
echo
echo "stage times:"
for i in "${!names[@]}"; do
  printf '  %-12s %5d.%d s\n' "${names[$i]}" $(( ms[i] / 1000 )) $(( ms[i] % 1000 / 100 ))
done
[[ -z $failed ]] || echo "  (stopped: stage '$failed' failed with exit code $rc)"
exit $rc
