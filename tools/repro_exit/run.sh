#!/usr/bin/env bash
# Reproduces the exit-time heap corruption of pythonfmu 0.7.0 FMUs on Linux.
#
#   tools/repro_exit/run.sh [FMU] [RUNS]
#
# Without FMU it builds ExitRepro.fmu (next to this script) with pythonfmu into
# a temp dir. Needs python3 with pythonfmu, fmpy, numpy, scipy; gcc; valgrind.
# It prints three measurements:
#   1. valgrind, one run of host.py: the invalid read in finalizePythonInterpreter
#      of a block that an earlier exit handler freed (deterministic);
#   2. host.py (fmpy.simulate_fmu + print) once at each of 48 FMU paths of
#      different lengths: how often the process aborts (depends on heap layout);
#   3. c_host (no Python of its own, libpython preloaded) RUNS times.
set -u
here=$(cd "$(dirname "$0")" && pwd)
python=${PYTHON:-python3}
runs=${2:-5}  # c_host runs
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

executable=$("$python" -c 'import sys; print(sys.executable)')
libpython=$("$python" -c 'import os, sysconfig as s; print(os.path.join(s.get_config_var("LIBDIR"), s.get_config_var("INSTSONAME")))')
headers=$("$python" -c 'import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), "c-code"))')
"$python" -c 'import sys, pythonfmu, fmpy, numpy, scipy; print("python", sys.version.split()[0], "pythonfmu", pythonfmu.__version__, "fmpy", fmpy.__version__, "numpy", numpy.__version__, "scipy", scipy.__version__)'

if [ $# -ge 1 ]; then
    fmu=$(realpath "$1")
else
    (cd "$work" && "$python" -m pythonfmu build -f "$here/ExitRepro.py" -d "$work" >/dev/null) || exit 1
    fmu=$work/ExitRepro.fmu
fi
echo "FMU: $fmu"

echo "== 1. valgrind, one run of host.py"
PYTHONMALLOC=malloc valgrind --undef-value-errors=no "$executable" "$here/host.py" "$fmu" >/dev/null 2>"$work/valgrind.txt"
echo "exit status $?; invalid reads/writes outside ld.so: $(grep -A1 -E 'Invalid (read|write)' "$work/valgrind.txt" | grep -E '^==[0-9]+==    at' | grep -vc 'strncmp')"
grep -A16 -E 'Invalid (read|write)' "$work/valgrind.txt" | grep -B1 -A15 -E 'finalizePythonInterpreter' | sed 's/^==[0-9]*== //'

echo "== 2. host.py once at each of 48 FMU paths, one character longer each time"
aborted=0
for n in $(seq 48); do
    dir=$work/p/$(printf 'd%.0s' $(seq "$n"))
    mkdir -p "$dir" && cp "$fmu" "$dir/"
    "$python" "$here/host.py" "$dir/$(basename "$fmu")" >/dev/null 2>"$work/err.txt"
    status=$?
    if [ $status -ne 0 ]; then
        aborted=$((aborted + 1))
        echo "path length +$n: exit status $status: $(tail -1 "$work/err.txt")"
    fi
done
echo "host.py: $aborted of 48 runs did not exit 0"

echo "== 3. c_host, $runs runs"
gcc -O1 -I "$headers" -o "$work/c_host" "$here/c_host.c" -ldl || exit 1
mkdir -p "$work/unpacked" && (cd "$work/unpacked" && unzip -q "$fmu")
library=$(ls "$work"/unpacked/binaries/linux64/*.so)
bad=0
for _ in $(seq "$runs"); do
    LD_PRELOAD=$libpython "$work/c_host" "$library" "file://$work/unpacked/resources" >/dev/null 2>"$work/err.txt"
    status=$?
    [ $status -ne 0 ] && bad=$((bad + 1)) && last="$status $(tail -1 "$work/err.txt")"
done
echo "c_host: $bad of $runs runs did not exit 0${last:+ (last: $last)}"
