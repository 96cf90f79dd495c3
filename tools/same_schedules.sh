#!/usr/bin/env bash
# Dump every corpus shader's bytecode and JSON schedule under a set of machines with one
# `texshade` binary, into a directory; run it with the base and the new binary and
# `diff -r` the two directories (see docs/perf.md, "Growth with the shader's length").
#
#   tools/same_schedules.sh BINARY OUTDIR [--long]
#
# The corpus: tests/shaders, examples/brdf, the shaders written inline in
# examples/scenes/*.toml; with --long also the generated long shaders (`few` 500-8,000
# on `wide`, `many` 500-2,000 on the default machine; needs the release `long_shader`
# example). A shader a machine refuses is recorded by its exit status and message.
set -u
bin=$(realpath "$1")
out=$2
long=${3:-}
root=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$out" "$work/m" "$work/s"

m=$work/m
echo 'name = "default"' > "$m/default.toml"
printf 'name = "wide"\nregisters_per_bank = 32\n' > "$m/wide.toml"
printf 'name = "bus2"\ninput_bus = 2\n' > "$m/bus2.toml"
printf 'name = "b4x16"\nregister_banks = 4\nregisters_per_bank = 16\n' > "$m/b4x16.toml"
printf 'name = "slots2"\nissue_slots = 2\n' > "$m/slots2.toml"
printf 'name = "slots8"\nissue_slots = 8\n' > "$m/slots8.toml"
printf 'name = "rp2"\nread_ports = 2\n' > "$m/rp2.toml"
printf 'name = "r4"\nregisters_per_bank = 4\n' > "$m/r4.toml"
printf 'name = "pe8"\nprocessing_elements = 8\noutput_bus = 2\n' > "$m/pe8.toml"
printf 'name = "narrow"\nissue_slots = 2\nregister_banks = 6\nregisters_per_bank = 12\nprocessing_elements = 2\n[latency]\nmultiply = 3\nmultiply_add = 4\n' \
    > "$m/narrow.toml"

cp "$root"/tests/shaders/*.tsh "$root"/examples/brdf/*.tsh "$work/s/"
python3 - "$work/s" "$root/examples/scenes" <<'PY'
import glob, os, re, sys
for f in sorted(glob.glob(sys.argv[2] + "/*.toml")):
    text = open(f).read()
    for k, m in enumerate(re.finditer(r'source\s*=\s*"""\n?(.*?)"""', text, re.S)):
        name = "scene-" + os.path.basename(f)[:-5] + f"-{k}.tsh"
        open(os.path.join(sys.argv[1], name), "w").write(m.group(1))
PY

one() { # shader machine-file tag
    local s=$1 mf=$2 tag=$3
    "$bin" compile "$s" --machine "$mf" --emit bytecode -o "$out/$tag.tsb" \
        >/dev/null 2>"$out/$tag.err"
    echo "exit $?" >>"$out/$tag.err"
    "$bin" compile "$s" --machine "$mf" --emit json -o "$out/$tag.json" \
        >/dev/null 2>>"$out/$tag.err"
}

for s in "$work"/s/*.tsh; do
    for mf in "$m"/*.toml; do
        one "$s" "$mf" "$(basename "$s" .tsh)@$(basename "$mf" .toml)"
    done
done
if [ "$long" = --long ]; then
    gen=$root/target/release/examples/long_shader
    for n in 500 1000 2000 4000 8000; do
        "$gen" "$n" few >"$work/few$n.tsh"
        one "$work/few$n.tsh" "$m/wide.toml" "long-few$n@wide"
    done
    for n in 500 1000 2000; do
        "$gen" "$n" many >"$work/many$n.tsh"
        one "$work/many$n.tsh" "$m/default.toml" "long-many$n@default"
    done
fi
ls "$out" | wc -l
