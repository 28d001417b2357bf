#!/usr/bin/env bash
# Runs the README's test command under the rounding of other CPUs, one setting after another,
# and prints one line per run: the setting, pytest's closing line and the wall time.
#
#   OPENBLAS_CORETYPE=Haswell|Sandybridge|Prescott  numpy's OpenBLAS kernel (FMA / AVX / SSE3)
#   NUMBA_CPU_NAME=generic                          the compiled batch kernel without AVX or FMA
#   burner                                          one busy-looping process per core meanwhile
#
# Usage: scripts/test_on_other_cpus.sh [SETTING ...]   (default: all of the above, then burner)
# A setting is NAME=VALUE (one environment variable), "default" (nothing forced) or "burner".
# Logs go to build/cpu-matrix/<setting>.log.  Exit status: the number of runs that failed.
set -uo pipefail
cd "$(dirname "$0")/.."
settings=("$@")
[ ${#settings[@]} -eq 0 ] && settings=(default OPENBLAS_CORETYPE=Haswell OPENBLAS_CORETYPE=Sandybridge
                                      OPENBLAS_CORETYPE=Prescott NUMBA_CPU_NAME=generic burner)
mkdir -p build/cpu-matrix
failed=0
for s in "${settings[@]}"; do
    log="build/cpu-matrix/${s//[^A-Za-z0-9_=-]/_}.log"
    envs=() burners=()
    case "$s" in
        default) ;;
        burner) for _ in $(seq "$(nproc)"); do python3 -c "while True: pass" & burners+=($!); done ;;
        *=*) envs=("$s") ;;
        *) echo "unknown setting: $s" >&2; exit 2 ;;
    esac
    start=$(date +%s)
    env "${envs[@]}" .venv/bin/python -m pytest -q -n 2 --dist loadfile -p no:cacheprovider > "$log" 2>&1
    rc=$?
    end=$(date +%s)
    [ ${#burners[@]} -gt 0 ] && kill "${burners[@]}" 2>/dev/null
    [ $rc -ne 0 ] && failed=$((failed + 1))
    printf '%-32s rc=%d  %4d s  %s\n' "$s" "$rc" $((end - start)) "$(tail -n 1 "$log")"
done
exit $failed
