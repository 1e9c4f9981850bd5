#!/usr/bin/env bash
# Localise a set of maps and score them (the pose tables of docs/localize.md and docs/mapping.md):
#   scripts/localize_runs.sh DND MAPDIR DATASET_PATTERN OUTDIR "SOURCES" "SEEDS" [dnd localize flags]
# MAPDIR holds one map per source and seed (MAPDIR/sfm7, MAPDIR/depth7); DATASET_PATTERN is a dataset
# folder with @ for the seed (e.g. data/tiny@). Every pose is logged (--min-confidence 0), so that
# scripts/localize_verdicts.py can apply any confidence threshold afterwards.
B=$1; M=$2; P=$3; O=$4; SRCS=$5; SEEDS=$6; shift 6; mkdir -p $O
for src in $SRCS; do for s in $SEEDS; do
  D=${P//@/$s}
  [ -d $M/$src$s ] || { echo "no map $M/$src$s"; continue; }
  nice $B localize --map $M/$src$s --input $D/query --out $O/${src}$s.txt --log $O/${src}$s.jsonl --threads 2 --min-confidence 0 "$@" > $O/${src}$s.loclog 2>&1
  $B eval pose --gt $D/query_gt --est $O/${src}$s.txt --json $O/${src}$s.json --threads 2 > /dev/null 2>&1
done; done
