#!/usr/bin/env bash
# A scripted trade loop (issue 5): three robots, each a separate `xmap serve` process on
# 127.0.0.1 with its own repository, drive forays through the street world under changing
# conditions and trade after each round with `xmap trade`: a tender of their newest experiences,
# a partner chosen by BANDIT-EXPLORE-EXPLOIT, the shopping list's products bought over git and
# merged with Γ_M. Run by the test suite (example-trade-loop), so it cannot rot.
#
# usage: examples/trade-loop.sh [WORKDIR] [ROUNDS]
set -euo pipefail
xmap() { "${XMAP:-xmap}" "$@"; }
work=${1:-$(mktemp -d "${TMPDIR:-/tmp}/xmap-trade-loop.XXXXXX")}
rounds=${2:-3}
mkdir -p "$work"
cd "$work"
work=$(pwd)
robots="robot1 robot2 robot3"

step() { printf '\n== %s\n' "$*"; }
json() { python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))' "$@"; }

stop_robots() {
	for r in $robots; do
		[ -s "$r.ready" ] && kill "$(json "$r.ready" 'j["pid"]')" 2>/dev/null || true
	done
}
trap stop_robots EXIT

step "a world of two streets, and three robots, each serving its own map"
printf 'ALPHA 4 40\nBETA 3 30\n' >catalogue
xmap world make --out world --catalogue catalogue
for r in $robots; do
	rm -f "$r.ready"
	[ -d "$r.xmap" ] || xmap init --agent "$r" "$r.xmap" >/dev/null
	xmap -C "$r.xmap" serve --ready-file "$work/$r.ready" --log "$work/$r.log" >/dev/null 2>&1 </dev/null &
done
for r in $robots; do
	for _ in $(seq 100); do [ -s "$r.ready" ] && break; sleep 0.1; done
	[ -s "$r.ready" ] || { echo "$r did not start serving" >&2; cat "$r.log" >&2; exit 1; }
	echo "$r: $(cat "$r.ready")"
done
market() { json "$1.ready" 'j["market"]'; }

# Who drives where, and under which light: robot1 and robot2 share ALPHA, robot3 keeps to BETA
# by day and drives ALPHA at night, which only it has seen.
street() { case $1 in robot3) [ "$2" -ge 2 ] && echo ALPHA || echo BETA ;; *) echo ALPHA ;; esac; }
condition() {
	case $1:$2 in
	robot3:2 | robot3:3) echo night ;;
	robot2:*) echo overcast ;;
	*) echo day ;;
	esac
}

for round in $(seq "$rounds"); do
	step "round $round: every robot drives a foray"
	for r in $robots; do
		s=$(street "$r" "$round")
		c=$(condition "$r" "$round")
		seed=$((round * 10 + ${r#robot}))
		xmap world foray -q --world world --street "$s" --condition "$c" --seed "$seed" --out "f-$r-$round" >/dev/null
		d=$work/f-$r-$round
		printf '%s %-5s %-8s ' "$r" "$s" "$c"
		xmap -C "$r.xmap" record --frames "$d/frames" --depth "$d/depth" --calib "$d/calib.yml" \
			--odometry "$d/odometry.txt" --labels "$d/labels.txt" -m "round $round: $s under $c" | head -n 1
	done

	step "round $round: every robot trades with the others"
	for r in $robots; do
		peers=()
		for o in $robots; do [ "$o" = "$r" ] || peers+=("$(market "$o")"); done
		xmap -C "$r.xmap" trade "${peers[@]}" --strategy bandit-explore-exploit --epsilon 0.3 --seed 1 \
			--shopping window --max-features 300 --budget 200000 --json >"trade-$r-$round.json"
		python3 - "trade-$r-$round.json" <<-'EOF'
		import json, sys
		j = json.load(open(sys.argv[1]))
		offers = ", ".join(f'{o["seller"]} {o["offer"]:.0f}' for o in j["offers"] if "seller" in o)
		bought = sum(p["nodes"] for p in j["purchases"])
		how = "explored" if j["explored"] else "by tender"
		print(f'{j["agent"]}: offers [{offers}] -> {",".join(j["partners"])} ({how}); '
		      f'{len(j["purchases"])} products of {len(j["wants"])} wanted, {bought} nodes')
		EOF
	done
done

step "what each robot believes of its sellers (mean price of what it bought, trades)"
for r in $robots; do
	xmap -C "$r.xmap" market beliefs
done | sed 's/^/  /'

step "every map is whole, and a git repository"
for r in $robots; do
	xmap -C "$r.xmap" fsck | tr '\n' ' '
	git -C "$r.xmap" fsck --strict --no-progress 2>&1 | grep -v '^Checking' || true
	echo "<- $r, $(xmap -C "$r.xmap" stats | tr '\n' ' ')"
done
echo "bytes and CPU time per state are in trade-*.json (.states)"
