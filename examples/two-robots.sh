#!/usr/bin/env bash
# The main job, for now: two robots record forays into their own repositories, trade over a
# real git transport, and converge to one map. (The fleet trade loop grows from this.)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
xmap() { "${XMAP:-xmap}" "$@"; }
work=${1:-$(mktemp -d "${TMPDIR:-/tmp}/xmap-example.XXXXXX")}
mkdir -p "$work"
cd "$work"
export GIT_COMMITTER_DATE='@1765584000 +0000'

step() { printf '\n== %s\n' "$*"; }

step "robot1 creates its map and records a foray along BROAD"
xmap init --agent robot1 robot1.xmap
xmap -C robot1.xmap record --nodes "$here/data/robot1-foray1.jsonl" -m "foray 1 along BROAD"

step "robot2 clones robot1's map (verified on arrival) and records a foray along ORI"
xmap clone robot1.xmap robot2.xmap
git -C robot2.xmap config xmap.agent robot2
xmap -C robot2.xmap record --nodes "$here/data/robot2-foray1.jsonl" -m "foray 1 along ORI"

step "robot1 drives BROAD again: new experiences, and one node deleted"
xmap -C robot1.xmap record --nodes "$here/data/robot1-foray2.jsonl" -m "foray 2 along BROAD"

step "the two maps have diverged"
echo "robot1 state: $(xmap -C robot1.xmap state)"
echo "robot2 state: $(xmap -C robot2.xmap state)"

step "robot1 fetches robot2's patches and compares node sets"
xmap -C robot1.xmap remote add robot2 ../robot2.xmap
xmap -C robot1.xmap fetch robot2
base=$(git -C robot1.xmap merge-base main robot2/main)
echo "common state:      $(xmap -C robot1.xmap state "$base")"
echo "robot1 since then: $(xmap -C robot1.xmap diff "$base" main --stat)"
echo "robot2 since then: $(xmap -C robot1.xmap diff "$base" robot2/main --stat)"

step "they trade: robot1 pulls robot2 (a union merge), robot2 pulls robot1"
xmap -C robot1.xmap pull -q robot2
xmap -C robot2.xmap pull -q origin
s1=$(xmap -C robot1.xmap state) s2=$(xmap -C robot2.xmap state)
echo "robot1 state: $s1"
echo "robot2 state: $s2"
if [ "$s1" = "$s2" ]; then echo "converged: one map on both robots"; else echo "DIVERGED" >&2; exit 1; fi

step "history of robot1"
xmap -C robot1.xmap log --oneline

step "the merged map"
xmap -C robot1.xmap stats
xmap -C robot1.xmap fsck

step "git sees a normal repository"
git -C robot1.xmap fsck --strict --no-progress && echo "git fsck --strict: clean"
git -C robot1.xmap log --format='%h %an %s' --graph main

echo
echo "repositories left in $work"
