#!/usr/bin/env bash
test_description='the data market between robot processes: xmap serve, xmap market, xmap trade,
over real git daemons and HTTP on 127.0.0.1, with hostile peers and a kill -9'
. "$(dirname "$0")/test-lib.sh"

VISP=/usr/share/visp-images-data/ViSP-images

foray_args() { # FORAY: the record options of a foray directory
	printf -- '--frames %s --depth %s --calib %s --odometry %s --labels %s' \
		"$TRASH/$1/frames" "$TRASH/$1/depth" "$TRASH/$1/calib.yml" "$TRASH/$1/odometry.txt" \
		"$TRASH/$1/labels.txt"
}

# serve ROBOT: starts ROBOT.xmap's xmap serve in the background, waits for its ready file.
serve() {
	rm -f "$TRASH/$1.ready" &&
	# Background processes must not hold the test's output open (fd 5 and the pipes).
	{ xmap -C "$TRASH/$1.xmap" serve --ready-file "$TRASH/$1.ready" --log "$TRASH/$1.log" \
		--timeout 2000 >"$TRASH/$1.serve" 2>&1 </dev/null 5>&- & } &&
	for i in $(seq 100); do
		test -s "$TRASH/$1.ready" && return 0
		sleep 0.1
	done
	echo "$1 did not become ready:" >&2
	cat "$TRASH/$1.serve" >&2
	return 1
}
market() { json_get "$TRASH/$1.ready" 'j["market"]'; }
pid_of() { json_get "$TRASH/$1.ready" 'j["pid"]'; }
stop() { # ROBOT [SIGNAL]
	p=$(pid_of "$1") && kill -"${2:-TERM}" "$p" && while kill -0 "$p" 2>/dev/null; do sleep 0.05; done
}
# Every background process writes its pid to a file (test bodies run in subshells).
stop_all() {
	for r in robot1 robot2 robot3 stranger proxy; do
		test -s "$TRASH/$r.ready" && kill "$(pid_of "$r")" 2>/dev/null
	done
	test -s "$TRASH/hostile.pid" && kill "$(cat "$TRASH/hostile.pid")" 2>/dev/null
	return 0
}
trap 'stop_all; test_at_exit_' EXIT

test_expect_success 'setup: a world, four forays, three robots that serve their maps' '
	test -f "$VISP/Klimt/Klimt.ppm" || {
		echo "missing $VISP: install visp-images-data (scripts/install-deps.sh)" >&2
		return 1
	} &&
	printf "ALPHA 4 40\nBETA 3 30\n" >catalogue &&
	xmap world make --out world --catalogue catalogue >/dev/null &&
	xmap world foray -q --world world --street ALPHA --seed 1 --out a1 >/dev/null &&
	xmap world foray -q --world world --street ALPHA --seed 2 --out a2 >/dev/null &&
	xmap world foray -q --world world --street BETA --seed 3 --out b3 >/dev/null &&
	xmap world foray -q --world world --street ALPHA --seed 4 --condition night --out a4 >/dev/null &&
	xmap init --agent robot1 robot1.xmap >/dev/null &&
	xmap init --agent robot2 robot2.xmap >/dev/null &&
	xmap init --agent robot3 robot3.xmap >/dev/null &&
	xmap -C robot1.xmap record $(foray_args a1) >/dev/null &&
	xmap -C robot2.xmap record $(foray_args a2) >/dev/null &&
	xmap -C robot3.xmap record $(foray_args b3) >/dev/null &&
	serve robot1 && serve robot2 && serve robot3 &&
	json_get robot1.ready "j[\"git\"]" >git-url &&
	grep "^git://127.0.0.1:[0-9]*/robot1.xmap$" git-url
'

test_expect_success 'a seller serves its map over git daemon, and a catalogue of products' '
	git ls-remote "$(cat git-url)" >refs &&
	grep "refs/heads/main$" refs &&
	xmap market catalogue "$(market robot1)" --json >cat.json &&
	test "$(json_get cat.json "j[\"agent\"]")" = robot1 &&
	test "$(json_get cat.json "j[\"policy\"]")" = label &&
	json_get cat.json "sorted(p[\"product\"] for p in j[\"products\"])" >products &&
	grep "\"ALPHA/0[0-3]\"" products &&
	git ls-remote "$(cat git-url)" >refs &&
	grep "refs/xmap/products/ALPHA%2F00$" refs
'

test_expect_success 'xmap trade --strategy all buys from every seller and learns their value' '
	xmap -C robot1.xmap trade "$(market robot2)" "$(market robot3)" --strategy all --json >t1.json &&
	test_json_valid t1.json &&
	test "$(json_get t1.json "j[\"partners\"]")" = "[\"robot2\", \"robot3\"]" &&
	test "$(json_get t1.json "len(j[\"purchases\"])")" = 2 &&
	test "$(json_get t1.json "j[\"beliefs\"][\"robot2\"][\"after\"][\"count\"]")" = 1 &&
	test "$(json_get t1.json "j[\"beliefs\"][\"robot2\"][\"before\"][\"count\"]")" = 0 &&
	# robot2 drove the same street: its offer localised some of the sample; robot3 did not.
	test "$(json_get t1.json "[o[\"localised\"] > 0 for o in j[\"offers\"]]")" = "[true, false]" &&
	xmap -C robot1.xmap market beliefs --json >b.json &&
	test "$(json_get b.json "j[\"trades\"]")" = 1 &&
	test "$(json_get b.json "sorted(j[\"sellers\"])")" = "[\"robot2\", \"robot3\"]" &&
	xmap -C robot1.xmap fsck >fsck &&
	git -C robot1.xmap log --format=%s refs/xmap/market/ledger >ledger-log &&
	grep "^Ledger: trade 0$" ledger-log &&
	git -C robot1.xmap fsck --strict --no-progress
'

test_expect_success 'buying one product brings just its nodes; the seller records the sale' '
	xmap -C robot3.xmap market buy "$(market robot1)" ALPHA/01 --json >buy.json &&
	test "$(json_get buy.json "j[\"product\"]")" = ALPHA/01 &&
	test "$(json_get buy.json "j[\"nodes\"] > 0")" = true &&
	xmap -C robot3.xmap export >r3.jsonl &&
	# The product and what closes it (supersessions, matches), not all of the seller map.
	xmap -C robot1.xmap stats --json >r1-stats.json &&
	test "$(json_get buy.json "j[\"nodes\"]")" -lt "$(json_get r1-stats.json "j[\"nodes\"] + j[\"tombstones\"]")" &&
	grep -q "\"product\":\"ALPHA/01\"" r3.jsonl &&
	xmap -C robot3.xmap fsck >fsck &&
	xmap market advise "$(market robot1)" --json >adv.json &&
	test "$(json_get adv.json "[a[\"product\"] for a in j[\"advertisements\"]]")" = "[\"ALPHA/01\"]" &&
	xmap -C robot3.xmap market advise --json >own.json &&
	test "$(json_get own.json "[(a[\"product\"], a[\"seller\"]) for a in j[\"advisories\"]]")" = "[[\"ALPHA/01\", \"robot1\"]]"
'

test_expect_success 'a window shopper buys the current product and its neighbours from the partner' '
	xmap -C robot2.xmap trade "$(market robot1)" --strategy bandit-exploit --shopping window \
		--product ALPHA/01 --json >w.json &&
	test "$(json_get w.json "[w[\"product\"] for w in j[\"wants\"]]")" = "[\"ALPHA/01\", \"ALPHA/00\", \"ALPHA/02\"]" &&
	test "$(json_get w.json "sorted(p[\"product\"] for p in j[\"purchases\"])")" = "[\"ALPHA/00\", \"ALPHA/01\", \"ALPHA/02\"]" &&
	test "$(json_get w.json "j[\"explored\"]")" = true
'

test_expect_success 'a shopper on recommendation also buys what the favourite seller sells best' '
	# robot3 bought ALPHA/01 from robot1 (its advisory: robot1 is its favourite for ALPHA/01).
	# robot1 advertises as its best seller whichever product it has sold most nodes of since.
	xmap market advise "$(market robot1)" --json >adv2.json &&
	best=$(json_get adv2.json "j[\"advertisements\"][0][\"product\"]") &&
	xmap -C robot2.xmap trade "$(market robot1)" "$(market robot3)" --shopping recommend \
		--product ALPHA/01 --json >r.json &&
	test "$(json_get r.json "j[\"wants\"][0]")" = "{\"product\": \"ALPHA/01\", \"seller\": null}" &&
	test "$(json_get r.json "j[\"wants\"][1:]")" = "[{\"product\": \"$best\", \"seller\": \"robot1\"}]" &&
	test "$(json_get r.json "j[\"states\"][\"advising\"][\"bytes_received\"] > 0")" = true
'

test_expect_success 'the sample never sends more than its budget, measured on the wire' '
	port=$(market robot2 | sed "s/.*://") &&
	{ xmap proxy --to "$port" --ready-file "$TRASH/proxy.ready" >proxy.out 2>&1 </dev/null 5>&- & } &&
	proxy=$! &&
	for i in $(seq 50); do test -s proxy.ready && break; sleep 0.1; done &&
	via=$(json_get proxy.ready "j[\"listen\"]") &&
	for budget in 4000 70000 150000; do
		xmap -C robot1.xmap market sample --budget $budget --max-features 300 --for "$via" \
			-o "$TRASH/s$budget.bin" --json >s.json &&
		test "$(json_get s.json "j[\"bytes\"] + j[\"overhead\"] <= $budget")" = true || return 1
	done &&
	test "$(json_get s.json "j[\"nodes\"] > 1")" = true &&
	test_must_fail --code=1 xmap -C robot1.xmap market sample --budget 100 --for "$via" -o "$TRASH/small.bin" 2>err &&
	grep "budget" err &&
	xmap market tender "$via" --sample s150000.bin --json >offer.json &&
	kill "$(pid_of proxy)" && wait "$proxy" &&
	tail -n 1 proxy.out >wire.json &&
	up=$(json_get wire.json "j[\"bytes_up\"]") &&
	test "$up" -le 150000 &&
	test "$up" -gt "$(wc -c <s150000.bin)" &&
	test "$(json_get offer.json "j[\"offers\"][0][\"bytes_sent\"]")" = "$up"
'

test_expect_success 'peers that are down, speak garbage or never answer cost a timeout, not the trade' '
	python3 -c "
import os, socket, threading, time
open(\"hostile.pid\", \"w\").write(str(os.getpid()))
def serve(s, junk):
    while True:
        c, _ = s.accept()
        if junk: c.recv(100); c.sendall(b\"\\x00\\xffnot http at all\\r\\n\\r\\n\" * 50); c.close()
        else: threading.Thread(target=lambda c=c: time.sleep(60), daemon=True).start()
ports = []
for junk in (True, False):
    s = socket.socket(); s.bind((\"127.0.0.1\", 0)); s.listen(8); ports.append(s.getsockname()[1])
    threading.Thread(target=serve, args=(s, junk), daemon=True).start()
open(\"hostile.ports\", \"w\").write(\" \".join(map(str, ports)) + \"\\n\")
time.sleep(120)" </dev/null 5>&- &
	for i in $(seq 50); do test -s hostile.ports && break; sleep 0.1; done &&
	read junk silent <hostile.ports &&
	start=$(date +%s) &&
	xmap -C robot2.xmap trade 127.0.0.1:1 127.0.0.1:$junk 127.0.0.1:$silent "$(market robot3)" \
		--strategy all --timeout 1000 --json >h.json 2>err &&
	test $(( $(date +%s) - start )) -lt 8 &&
	test "$(json_get h.json "j[\"partners\"]")" = "[\"robot3\"]" &&
	test "$(json_get h.json "len([o for o in j[\"offers\"] if \"error\" in o])")" = 3 &&
	grep "^warning: 127.0.0.1:1: " err &&
	grep "^warning: 127.0.0.1:$silent: .*timed out" err &&
	xmap -C robot2.xmap fsck >fsck &&
	xmap market catalogue "$(market robot3)" >/dev/null
'

test_expect_success 'a seller refuses garbage samples and oversized requests, and keeps serving' '
	printf "XSMP\001\377\377\377\377junk" >bad.bin &&
	test_must_fail --code=1 xmap market tender "$(market robot1)" --sample bad.bin 2>err &&
	grep "sample" err &&
	python3 -c "
import socket, sys
host, port = sys.argv[1].replace(\"http://\", \"\").split(\":\")
s = socket.create_connection((host, int(port)))
s.sendall(b\"POST /xmap/v1/tender HTTP/1.1\\r\\nHost: x\\r\\nContent-Type: application/x-xmap-sample\\r\\nContent-Length: 999999999\\r\\n\\r\\n\")
reply = s.recv(200)
assert b\" 413 \" in reply, reply
s = socket.create_connection((host, int(port)))
s.sendall(b\"POST /xmap/v1/tender HTTP/1.1\\r\\nHost: x\\r\\nContent-Length: 20\\r\\n\\r\\nXSMP\\x01\\x02\\x00\\x00\\x00\\xff\\xff\\xff\\xff0123456\")
reply = s.recv(400)
assert b\" 400 \" in reply, reply
" "$(market robot1)" &&
	grep "413\|400" robot1.log &&
	xmap market catalogue "$(market robot1)" >/dev/null
'

test_expect_success 'bad trade arguments are refused before anything is sent' '
	test_must_fail --code=1 xmap -C robot1.xmap trade nowhere --json 2>err &&
	grep "^error: .nowhere. is not a market address" err &&
	test_must_fail --code=1 xmap -C robot1.xmap trade "$(market robot2)" --strategy greedy 2>err &&
	grep "^error: unknown strategy .greedy." err &&
	test_must_fail --code=1 xmap -C robot1.xmap trade "$(market robot2)" --epsilon 1.5 2>err &&
	grep "^error: --epsilon must be in \[0, 1\]" err &&
	test_must_fail --code=1 xmap -C robot1.xmap trade "$(market robot2)" --shopping cheapest 2>err &&
	grep "^error: unknown shopping list .cheapest." err
'

test_expect_success 'a peer whose map has another vocabulary is refused by name' '
	xmap vocab train -o other.xvoc --k 4 --levels 2 "$TRASH/a1/frames" >/dev/null &&
	xmap init --agent stranger --vocabulary other.xvoc stranger.xmap >/dev/null &&
	{ xmap -C stranger.xmap serve --ready-file "$TRASH/stranger.ready" >/dev/null 2>&1 </dev/null 5>&- & } &&
	for i in $(seq 100); do test -s stranger.ready && break; sleep 0.1; done &&
	test_must_fail --code=1 xmap -C robot1.xmap trade "$(market stranger)" 2>err &&
	grep "^warning: .*stranger keeps a map of another format" err &&
	grep "^error: no seller answered the tender" err
'

test_expect_success 'CENTRAL: robots trade through one bare repository behind git daemon' '
	xmap init central.xmap >/dev/null &&
	url=$(start_git_daemon "$TRASH/central.pid" central.xmap)/central.xmap &&
	xmap -C robot2.xmap trade --strategy central "$url" --json >c2.json &&
	xmap -C robot3.xmap trade --strategy central "$url" --json >c3.json &&
	xmap -C robot2.xmap trade --strategy central "$url" --json >c2b.json &&
	kill "$(cat central.pid)" &&
	test "$(json_get c3.json "j[\"strategy\"]")" = central &&
	# All three hold one history: robot3 merged what robot2 pushed and pushed the result.
	test "$(git -C central.xmap rev-parse main)" = "$(git -C robot2.xmap rev-parse main)" &&
	test "$(git -C central.xmap rev-parse main)" = "$(git -C robot3.xmap rev-parse main)" &&
	test "$(json_get c3.json "j[\"objects\"] > 0")" = true &&
	xmap -C central.xmap fsck >/dev/null &&
	test_must_fail --code=1 xmap -C robot2.xmap trade --strategy central "$url" "$(market robot1)" 2>err &&
	grep "exactly one server" err
'

test_expect_success 'a robot without street labels names its products by clusters of visual words' '
	git clone -q --bare robot1.xmap words.xmap &&
	git -C words.xmap config xmap.market.policy words &&
	xmap -C words.xmap market catalogue --json >words.json &&
	test "$(json_get words.json "j[\"policy\"]")" = words &&
	json_get words.json "[p[\"product\"] for p in j[\"products\"]]" >wp &&
	grep "\"words/2/[0-9]*\"" wp &&
	git -C words.xmap config xmap.market.level 9 &&
	test_must_fail --code=1 xmap -C words.xmap market catalogue 2>err &&
	grep "xmap.market.level 9 is not below" err
'

test_expect_success 'beliefs, purchases and sales survive kill -9 and a restart' '
	xmap -C robot1.xmap market beliefs --json >before1.json &&
	xmap -C robot1.xmap market advise --json >sales-before.json &&
	stop robot1 KILL &&
	stop robot3 KILL &&
	serve robot1 && serve robot3 &&
	xmap -C robot1.xmap market beliefs --json >after1.json &&
	test_cmp before1.json after1.json &&
	xmap market advise "$(market robot1)" --json >sales-after.json &&
	test "$(json_get sales-after.json "j[\"advertisements\"]")" = "$(json_get sales-before.json "j[\"advertisements\"]")" &&
	git -C robot1.xmap fsck --strict --no-progress &&
	xmap -C robot1.xmap fsck >/dev/null &&
	xmap -C robot1.xmap trade "$(market robot2)" "$(market robot3)" --json >t2.json &&
	test "$(json_get t2.json "j[\"trade\"]")" = 1
'

test_expect_success 'the next trade samples the new foray, and the cursor moves on' '
	xmap -C robot2.xmap record $(foray_args a4) >rec.out &&
	added=$(sed -n "s/.* \([0-9]*\) experiences added$/\1/p" rec.out) &&
	test "$added" -gt 0 &&
	xmap -C robot2.xmap market sample --budget 10000000 -o all.bin --json >all.json &&
	xmap -C robot2.xmap trade "$(market robot1)" --budget 10000000 --json >n1.json &&
	test "$(json_get n1.json "j[\"sample\"][\"nodes\"]")" -le "$added" &&
	test "$(json_get n1.json "j[\"sample\"][\"nodes\"]")" -lt "$(json_get all.json "j[\"nodes\"]")" &&
	git -C robot2.xmap cat-file blob refs/xmap/market/cursor:head >cursor &&
	test "$(cat cursor)" = "$(git -C robot2.xmap rev-parse main)" &&
	stop_all &&
	for i in $(seq 50); do
		pgrep -f "git-daemon.*$TRASH" >/dev/null || break
		sleep 0.1
	done &&
	! pgrep -f "git-daemon.*$TRASH"
'

test_done
