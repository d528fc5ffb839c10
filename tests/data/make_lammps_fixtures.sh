#!/usr/bin/env bash
# Regenerate the LAMMPS fixtures of tests/readers/test_lammps.py with the Debian lammps
# package (apt-get install -y lammps; LAMMPS 29 Sep 2021 made the committed files).
#   bash tests/data/make_lammps_fixtures.sh [OUTDIR]      (default: tests/data/lammps)
# A 174-bead drum (R = 18 mm, period 12 mm, 3 mm beads) settles for 0.2 s while turning at
# 35 rpm (units si), its state is written once and rewritten in cgs digit for digit
# (si_to_cgs.py), and the two twins each turn 2000 steps more and dump three frames,
# every 200 steps: the first is the set-up frame of the dumping run.
set -euo pipefail
here="$(cd "$(dirname "$0")/lammps" && pwd)"
out="$(mkdir -p "${1:-$here}" && cd "${1:-$here}" && pwd)"
lmp="${LMP:-$(command -v lmp || command -v lmp_serial || command -v lmp_stable)}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
cp "$here"/in.drum "$here"/in.dump.* .
run() { "$lmp" -nocite -screen none -in in.drum "$@"; }
run -var style si -var L 1 -var M 1 -var stage settle -log log.settle
python3 "$here/si_to_cgs.py" data.settled.si data.settled.cgs
run -var style si -var L 1 -var M 1 -var stage dump -var datain data.settled.si -log log.si
run -var style cgs -var L 100 -var M 1000 -var stage dump -var datain data.settled.cgs -log log.cgs
# the si atoms stay plain text, the rest is gzipped (-n: no time stamp, reproducible bytes)
cp atoms.si.dump "$out/"
for f in contacts.si.dump atoms.cgs.dump contacts.cgs.dump; do gzip -9n -c "$f" > "$out/$f.gz"; done
grep -m1 '^LAMMPS' log.si > "$out/VERSION"
# LIGGGHTS preset (apt-get install -y liggghts): a mesh drum, pair/gran/local + wall/gran/local
liggghts="${LIGGGHTS:-$(command -v liggghts || true)}"
if [ -n "$liggghts" ]; then
  mkdir -p "$out/liggghts" lig
  (cd lig && cp "$here"/liggghts/in.drum . && python3 "$here/liggghts/drum_stl.py" 0.018 0.012 72 \
     && "$liggghts" -in in.drum -log log.liggghts > /dev/null \
     && for f in atoms pairs walls; do gzip -9n -c "$f.liggghts.dump" > "$out/liggghts/$f.liggghts.dump.gz"; done \
     && grep -m1 '^LIGGGHTS' log.liggghts > "$out/liggghts/VERSION" || true)
fi
ls -lR "$out"
