#!/usr/bin/env bash
# run-stages.sh NAME COMMAND [NAME COMMAND ...]: run each COMMAND (a shell command line) in order and
# stop at the first that fails; at the end, passed or failed, print one line per stage with its
# wall time, so that a slow stage shows in every log (make test).
#
# A NAME ending in '&' runs beside the stage after it (both start together; the run goes on when
# both have ended): make test runs the emulated rig guest, which keeps about one core busy, beside
# the native unit tests. Its output is held in a file and shown, whole, when it ends, so that the
# two stages' lines do not interleave.
set -uo pipefail
names=() ms=() rc=0 failed=
now_ms() { echo $(( $(date +%s%N) / 1000000 )); }
total_start=$(now_ms)
bg_pid= bg_name= bg_start= bg_log=
trap '[[ -n $bg_pid ]] && kill -- -"$bg_pid" 2>/dev/null; [[ -n $bg_log ]] && rm -f "$bg_log"' EXIT

# waits for the stage running beside, shows its output, records its time; its exit code
join_beside() {
  local code
  wait "$bg_pid"; code=$?
  echo
  echo "---- stage '$bg_name' (ran beside the stage before) ----"
  cat "$bg_log"
  echo "---- end of stage '$bg_name' ----"
  names+=("$bg_name"); ms+=($(( $(now_ms) - bg_start )))
  rm -f "$bg_log"; bg_pid= bg_log=
  return "$code"
}

while [[ $# -ge 2 ]]; do
  name=$1 cmd=$2; shift 2
  if [[ $name == *'&' ]]; then
    bg_name=${name%&} bg_log=$(mktemp) bg_start=$(now_ms)
    # its own process group (set -m), so that a stop takes its children (QEMU) with it
    set -m
    bash -eo pipefail -c "$cmd" >"$bg_log" 2>&1 &
    bg_pid=$!
    set +m
    continue
  fi
  start=$(now_ms)
  bash -eo pipefail -c "$cmd"; rc=$?
  names+=("$name"); ms+=($(( $(now_ms) - start )))
  if [[ -n $bg_pid ]]; then
    join_beside; bg_rc=$?
    if [[ $rc -eq 0 && $bg_rc -ne 0 ]]; then rc=$bg_rc; name=$bg_name; fi
  fi
  if [[ $rc -ne 0 ]]; then failed=$name; break; fi
done
if [[ -n $bg_pid && -z $failed ]]; then  # a '&' stage given last: nothing to run beside
  join_beside; rc=$?
  [[ $rc -eq 0 ]] || failed=$bg_name
fi
names+=("total"); ms+=($(( $(now_ms) - total_start )))
echo
echo "stage times:"
for i in "${!names[@]}"; do
  printf '  %-12s %5d.%d s\n' "${names[$i]}" $(( ms[i] / 1000 )) $(( ms[i] % 1000 / 100 ))
done
[[ -z $failed ]] || echo "  (stopped: stage '$failed' failed with exit code $rc)"
exit $rc
