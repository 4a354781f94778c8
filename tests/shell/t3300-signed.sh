#!/usr/bin/env bash
test_description='signed patches: with commit.gpgSign and gpg.format=ssh xmap signs every commit
as git does, git verify-commit agrees; a repository with xmap.requireSigned and allowed signers
refuses in fetch, pull, merge, fsck and the CENTRAL hook any commit that is unsigned, signed by
a key not on the list, or signed by one robot in the name of another, naming the commit and
changing nothing'
. "$(dirname "$0")/test-lib.sh"

daemon_stop() {
	test -f "$TRASH/daemon.pid" && kill "$(cat "$TRASH/daemon.pid")" 2>/dev/null
	return 0
}
trap 'daemon_stop; test_at_exit_' EXIT

# signing REPO KEY: REPO signs its commits with KEY.
signing() {
	git -C "$1" config commit.gpgSign true &&
	git -C "$1" config gpg.format ssh &&
	git -C "$1" config user.signingKey "$TRASH/keys/$2"
}

test_expect_success 'setup: keys for two robots and an intruder; a fleet of clones' '
	mkdir keys &&
	for k in robot1 robot2 mallory; do
		ssh-keygen -q -t ed25519 -N "" -C $k -f keys/$k || return 1
	done &&
	xmap init --agent robot1 base.xmap >/dev/null &&
	for r in robot1 robot2 mallory; do
		xmap clone -q base.xmap $r.xmap &&
		git -C $r.xmap config xmap.agent $r || return 1
	done &&
	signing robot1.xmap robot1 &&
	signing robot2.xmap robot2 &&
	for r in robot1 robot2; do
		xmap -C robot2.xmap signers add $r "$TRASH/keys/$r.pub" || return 1
	done &&
	git -C robot2.xmap config xmap.requireSigned true
'

test_expect_success 'a signing robot signs its patches as git does, and git verify-commit agrees' '
	make_nodes 3 a0000000 --edges --agent=robot1 >r1.jsonl &&
	xmap -C robot1.xmap record --nodes "$TRASH/r1.jsonl" >/dev/null &&
	git -C robot1.xmap cat-file commit HEAD >commit &&
	grep "^gpgsig -----BEGIN SSH SIGNATURE-----$" commit &&
	xmap -C robot1.xmap signers add robot1 "$TRASH/keys/robot1.pub" &&
	git -C robot1.xmap verify-commit HEAD 2>verify &&
	grep "Good \"git\" signature for robot1 with ED25519 key" verify &&
	xmap -C robot1.xmap signers list >list &&
	test "$(cut -d" " -f1,2 list)" = "robot1 ssh-ed25519" &&
	git -C robot1.xmap fsck --strict --no-progress
'

test_expect_success 'pull takes signed patches from an allowed signer, and signs its merge' '
	make_nodes 2 b0000000 --agent=robot2 >r2.jsonl &&
	xmap -C robot2.xmap record --nodes "$TRASH/r2.jsonl" >/dev/null &&
	xmap -C robot2.xmap pull -q "$TRASH/robot1.xmap" &&
	git -C robot2.xmap cat-file -p HEAD >merge &&
	test "$(grep -c "^parent " merge)" = 2 &&
	git -C robot2.xmap verify-commit HEAD &&
	xmap -C robot2.xmap fsck >/dev/null
'

test_expect_success 'an unsigned patch is refused by fetch and pull, naming the commit; nothing changes' '
	make_nodes 1 c0000000 --agent=mallory >m1.jsonl &&
	xmap -C mallory.xmap pull -q "$TRASH/robot2.xmap" &&
	xmap -C mallory.xmap record --nodes "$TRASH/m1.jsonl" >/dev/null &&
	bad=$(git -C mallory.xmap rev-parse --short=12 HEAD) &&
	repo_snapshot robot2.xmap before &&
	test_must_fail --code=1 xmap -C robot2.xmap pull -q "$TRASH/mallory.xmap" 2>err &&
	grep "^error: refusing commit $bad: it is unsigned, and this repository takes signed patches only" err &&
	test_must_fail --code=1 xmap -C robot2.xmap fetch -q "$TRASH/mallory.xmap" 2>err &&
	grep "refusing commit $bad" err &&
	test_repo_unchanged robot2.xmap before &&
	! test -e robot2.xmap/FETCH_HEAD.new
'

# refused_pull PEER WHY: robot2 refuses to pull PEER's newest commit, saying WHY; nothing changes.
refused_pull() {
	bad=$(git -C $1 rev-parse --short=12 HEAD) &&
	repo_snapshot robot2.xmap before &&
	test_must_fail --code=1 xmap -C robot2.xmap pull -q "$TRASH/$1" 2>err &&
	grep "^error: refusing commit $bad: $2" err &&
	test_repo_unchanged robot2.xmap before
}

# signed_clone NAME AGENT KEY: a clone of robot2 recording as AGENT, signing with KEY, with one
# patch of its own.
signed_clone() {
	rm -rf $1 && xmap clone -q robot2.xmap $1 &&
	git -C $1 config xmap.agent $2 &&
	signing $1 $3 &&
	make_nodes 1 "$4" --agent=$2 >$1.jsonl &&
	xmap -C $1 record --nodes "$TRASH/$1.jsonl" >/dev/null &&
	git -C $1 cat-file commit HEAD | grep -q "^gpgsig "
}

test_expect_success 'a patch signed by a key not on the list is refused' '
	signed_clone mallory2.xmap mallory mallory d0000000 &&
	refused_pull mallory2.xmap "not signed by an allowed signer of .mallory."
'

test_expect_success 'a robot that signs in the name of another is refused' '
	signed_clone forger.xmap robot1 robot2 d1000000 &&
	refused_pull forger.xmap "not signed by an allowed signer of .robot1."
'

test_expect_success 'merge refuses what plain git fetched unchecked; fsck names the bad signature' '
	git -C robot2.xmap fetch -q "$TRASH/mallory.xmap" +main:refs/remotes/mallory/main &&
	bad=$(git -C robot2.xmap rev-parse --short=12 mallory/main) &&
	repo_snapshot robot2.xmap before &&
	test_must_fail --code=1 xmap -C robot2.xmap merge mallory/main 2>err &&
	grep "^error: refusing commit $bad: it is unsigned" err &&
	test_repo_unchanged robot2.xmap before &&
	test_must_fail --code=1 xmap -C robot2.xmap fsck mallory/main >out &&
	grep "^bad-signature $(git -C robot2.xmap rev-parse mallory/main): refusing commit $bad" out &&
	xmap -C robot2.xmap fsck >/dev/null
'

test_expect_success 'the CENTRAL hook refuses unsigned pushes and takes signed ones' '
	git clone -q --bare robot2.xmap central.xmap &&
	xmap -C central.xmap hooks install >/dev/null &&
	for r in robot1 robot2; do
		xmap -C central.xmap signers add $r "$TRASH/keys/$r.pub" || return 1
	done &&
	git -C central.xmap config xmap.requireSigned true &&
	url=$(start_git_daemon "$TRASH/daemon.pid" central.xmap) &&
	before=$(git -C central.xmap rev-parse main) &&
	test_must_fail xmap -C mallory.xmap push "$url/central.xmap" 2>err &&
	grep "bad-signature" err &&
	test "$(git -C central.xmap rev-parse main)" = "$before" &&
	make_nodes 1 e0000000 --agent=robot2 >r2b.jsonl &&
	xmap -C robot2.xmap record --nodes "$TRASH/r2b.jsonl" >/dev/null &&
	xmap -C robot2.xmap push -q "$url/central.xmap" &&
	test "$(git -C central.xmap rev-parse main)" = "$(git -C robot2.xmap rev-parse main)"
'

test_expect_success 'signing that cannot be done is refused before anything is written' '
	repo_snapshot robot1.xmap before &&
	make_nodes 1 f0000000 --agent=robot1 >f.jsonl &&
	git -C robot1.xmap config gpg.format openpgp &&
	test_must_fail --code=1 xmap -C robot1.xmap record --nodes "$TRASH/f.jsonl" 2>err &&
	grep "xmap signs with SSH keys only: set gpg.format=ssh" err &&
	git -C robot1.xmap config gpg.format ssh &&
	git -C robot1.xmap config user.signingKey "$TRASH/keys/nobody" &&
	test_must_fail --code=1 xmap -C robot1.xmap record --nodes "$TRASH/f.jsonl" 2>err &&
	grep "user.signingKey: no key file" err &&
	test_repo_unchanged robot1.xmap before &&
	git -C robot1.xmap config user.signingKey "$TRASH/keys/robot1"
'

test_expect_success 'signers: a duplicate and a bad key are refused, remove takes a signer off' '
	test_must_fail --code=1 xmap -C robot2.xmap signers add robot1 "$TRASH/keys/robot1.pub" 2>err &&
	grep "robot1 may sign with that key already" err &&
	echo "not a key" >junk.pub &&
	test_must_fail --code=1 xmap -C robot2.xmap signers add robot3 "$TRASH/junk.pub" 2>err &&
	grep "is not an SSH public key" err &&
	test_must_fail --code=1 xmap -C robot2.xmap signers add "bad name" "$TRASH/keys/robot1.pub" &&
	xmap -C robot2.xmap signers remove robot1 &&
	xmap -C robot2.xmap signers list >list &&
	test "$(cut -d" " -f1 list)" = robot2 &&
	test_must_fail --code=1 xmap -C robot2.xmap signers remove robot1 2>err &&
	grep "robot1 is not an allowed signer" err
'

# test_done removes the trash and the EXIT trap: stop the servers first.
daemon_stop
test_done
