#!/usr/bin/env bash
# The main job, for now: two robots record forays into their own repositories, trade over a
# real git transport, and converge to one map. (The fleet trade loop grows from this.)
# The views are toy camera frames (data/generate.py): robot2 drives part of a street that
# robot1 drove too, and the trade's Γ_M merge finds the views that show one place and keeps
# the better of each (more VO inliers), as a localiser-decided supersession.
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

step "robot1 drives on along BROAD past the junction: new places, and one node deleted"
xmap -C robot1.xmap record --nodes "$here/data/robot1-foray2.jsonl" -m "foray 2 along BROAD"

step "robot2 returns to the junction and drives part of that stretch of BROAD too"
xmap -C robot2.xmap record --nodes "$here/data/robot2-foray2.jsonl" -m "foray 2 along BROAD"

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

# Γ_M (the default merge policy): the localiser compares the views robot1 recorded since the
# robots parted with those robot2 did; of two views of one place the one with more VO inliers
# stays live and the other is superseded by it.
step "they trade: robot1 pulls robot2 (a Γ_M merge), robot2 pulls robot1 (a fast-forward)"
merged=$(xmap -C robot1.xmap pull -q robot2)
echo "$merged"
xmap -C robot2.xmap pull -q origin
s1=$(xmap -C robot1.xmap state) s2=$(xmap -C robot2.xmap state)
echo "robot1 state: $s1"
echo "robot2 state: $s2"
if [ "$s1" = "$s2" ]; then echo "converged: one map on both robots"; else echo "DIVERGED" >&2; exit 1; fi
matched=$(printf '%s\n' "$merged" | sed -n 's/.*; \([0-9][0-9]*\) pairs matched, .*/\1/p')
superseded=$(printf '%s\n' "$merged" | sed -n 's/.*pairs matched, \([0-9][0-9]*\) superseded.*/\1/p')
if [ -z "$matched" ] || [ -z "$superseded" ] || [ "$matched" -eq 0 ] || [ "$superseded" -eq 0 ]; then
	echo "Γ_M matched or superseded nothing: $merged" >&2
	exit 1
fi
echo "Γ_M: $matched pairs of views showed one place; $superseded views superseded"

step "the Γ_M merge commit records the localiser's verdicts and what they decided"
shown=$(xmap -C robot1.xmap show main)
printf '%s\n' "$shown" | awk '/^[-+~] /{diff=1} !diff'
[ "$(printf '%s\n' "$shown" | grep -c '^ *match ')" -eq "$matched" ] ||
	{ echo "the merge commit does not list $matched matches" >&2; exit 1; }
[ "$(printf '%s\n' "$shown" | grep -c '^ *supersede ')" -eq "$superseded" ] ||
	{ echo "the merge commit does not list $superseded supersessions" >&2; exit 1; }

# The views have 2D keypoints only, so the match verifies geometry without observing the
# relative pose: the identity stands for it (xmap-merge(1)).
step "a superseded view: out of the live map, its content kept, the survivor named"
loser=$(printf '%s\n' "$shown" | sed -n 's/^ *supersede \([^ ]*\) by .*/\1/p' | sed -n 1p)
node=$(xmap -C robot1.xmap show "$loser")
printf '%s\n' "$node"
printf '%s\n' "$node" | grep -qx 'status superseded' || { echo "$loser is not superseded" >&2; exit 1; }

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
