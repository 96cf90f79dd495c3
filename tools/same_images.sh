#!/usr/bin/env bash
# Render every example scene and every peer sampler scene with one `texshade` binary,
# under each engine and sampler precision and each instruction-set copy the CPU has, into
# a directory; run it with the base and the new binary and `diff -r` the two directories.
# A speed change to the sampler, the band or the VM must leave the directory byte-identical.
#
#   tools/same_images.sh BINARY OUTDIR [SIZE]      (SIZE default 256: WxW)
#
# A scene an engine refuses is recorded by its message and exit status (`NAME.err`).
set -u
bin=$(realpath "$1")
out=$2
size=${3:-256}
root=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$out"

isas=(portable)
grep -qw avx2 /proc/cpuinfo && isas+=(avx2)
grep -qw avx512bw /proc/cpuinfo && isas+=(avx512)

scenes=("$root"/examples/scenes/*.toml)
# The peer scenes live beside the repository (../shared/peers); PEERS=DIR points elsewhere
# (a worktree's parent has none).
peers=${PEERS:-$root/../shared/peers}/samplers
if [ -d "$peers" ]; then
    scenes+=("$peers"/*.toml)
else
    echo "no peer scenes at $peers (set PEERS): example scenes only" >&2
fi

for isa in "${isas[@]}"; do
    for scene in "${scenes[@]}"; do
        name=$(basename "$(dirname "$scene")")-$(basename "$scene" .toml)
        for mode in "vm exact" "vm unorm8" "lowp unorm8" "naive exact"; do
            set -- $mode
            # The naive interpreter is the oracle and slow: the portable copy only.
            [ "$1" = naive ] && [ "$isa" != portable ] && continue
            file=$out/$isa-$name-$1-$2
            # The summary on standard error carries timings: kept only for a refusal.
            if TEXSHADE_ISA=$isa "$bin" render "$scene" --size "${size}x${size}" \
                --engine "$1" --sampler "$2" -q -o "$file.png" 2> "$file.err"; then
                rm -f "$file.err"
            else
                echo "exit $?" >> "$file.err"
            fi
        done
    done
done
ls "$out" | wc -l | xargs echo "files:"
