#!/bin/sh
# One pipeline stage of one study case, through the installed CLI.
#
#   run_stage.sh STLMISSION STAGE INPUT OUTPUT STATUS [UPSTREAM_STATUS [OPTION...]]
#
# Runs "$STLMISSION -q STAGE INPUT -o OUTPUT OPTION..." (stderr to STATUS's .log; an
# UPSTREAM_STATUS of "" or "-" means none) and writes the
# status file STATUS, one line: "STAGE EXIT_CODE WALL_SECONDS". Exit codes 3 (infeasible)
# and 4 (unsatisfied: the artefact is still written) are results, not failures: the
# status records them and this script succeeds, so the workflow carries on with the study.
# Any other non-zero code (bad input, a bug) fails the rule. When UPSTREAM_STATUS holds
# a code other than 0 or 4 (so there is no usable input artefact), the stage is not run:
# the status reads "STAGE skipped UPSTREAM_STAGE:CODE". OUTPUT is a declared output of the
# workflow's rule, so it always exists afterwards: when the stage made no artefact
# (infeasible or skipped) it is an empty file (no stale artefact of an earlier run
# survives, and no stlmission reader accepts it); the status says why.
set -u
cli=$1 stage=$2 input=$3 output=$4 status=$5 upstream=${6:-}
shift $(($# < 6 ? $# : 6))
[ "$upstream" = - ] && upstream=
log=${status%.status}.log
tmp=$status.tmp.$$

if [ -n "$upstream" ]; then
    read -r up_stage up_code _rest < "$upstream" || { echo "$upstream: unreadable" >&2; exit 1; }
    case $up_code in
        0|4) ;;
        *)
            : > "$output"
            echo "upstream $up_stage exited $up_code: $stage not run" > "$log"
            echo "$stage skipped $up_stage:$up_code" > "$tmp" && mv -f "$tmp" "$status"
            exit 0 ;;
    esac
fi

start=$(date +%s.%N)
$cli -q "$stage" "$input" -o "$output" "$@" 2> "$log"
code=$?
end=$(date +%s.%N)
case $code in
    0|3|4)
        [ "$code" = 3 ] && : > "$output"
        wall=$(awk -v a="$start" -v b="$end" 'BEGIN { printf "%.2f", b - a }')
        echo "$stage $code $wall" > "$tmp" && mv -f "$tmp" "$status"
        exit 0 ;;
    *)
        echo "$0: '$cli $stage $input' failed with exit code $code (see $log):" >&2
        tail -n 3 "$log" >&2
        rm -f "$status"
        exit "$code" ;;
esac
