#!/usr/bin/env bash
# Lints the man pages in MANDIR: every *.1 and *.5 page must format with
# `groff -man -ww -z` without an error or a warning (groff exits 0 on
# warnings, so its stderr must also be empty) and must have the sections
# NAME, DESCRIPTION and SEE ALSO, plus SYNOPSIS and EXIT STATUS for
# section 1 pages.
#
# Usage: tests/lint-man.sh MANDIR
# Prints one line per page (`ok PAGE`, or `FAIL PAGE` followed by the reasons
# and groff's messages), then `N passed, M failed` as the last line.
# Exits 0 only when every page passes, 1 when a page fails or there is none,
# 2 on a usage error.
set -u

if [ $# -ne 1 ] || [ "$1" = -h ] || [ "$1" = --help ]; then
	echo "usage: tests/lint-man.sh MANDIR" >&2
	exit 2
fi
mandir=$1
if [ ! -d "$mandir" ]; then
	echo "error: not a directory: '$mandir'" >&2
	exit 2
fi
if ! command -v groff >/dev/null 2>&1; then
	echo "error: groff not found (install groff-base)" >&2
	exit 2
fi

# Section names as written after .SH, with or without quotes.
has_section() { # FILE NAME
	grep -Eq "^\.SH[[:space:]]+\"?$2\"?[[:space:]]*\$" "$1"
}

passed=0
failed=0
shopt -s nullglob
pages=("$mandir"/*.1 "$mandir"/*.5)
errfile=$(mktemp) || exit 2
trap 'rm -f "$errfile"' EXIT

for page in "${pages[@]}"; do
	problems=()

	groff -man -ww -z "$page" 2>"$errfile"
	rc=$?
	if [ "$rc" -ne 0 ]; then
		problems+=("groff exited $rc")
	fi
	if [ -s "$errfile" ]; then
		problems+=("groff printed on stderr:")
		while IFS= read -r line; do
			problems+=("  $line")
		done <"$errfile"
	fi

	required=(NAME DESCRIPTION "SEE ALSO")
	case $page in
	*.1) required=(NAME SYNOPSIS DESCRIPTION "EXIT STATUS" "SEE ALSO") ;;
	esac
	for section in "${required[@]}"; do
		has_section "$page" "$section" ||
			problems+=("missing section $section")
	done

	if [ ${#problems[@]} -eq 0 ]; then
		passed=$((passed + 1))
		echo "ok $page"
	else
		failed=$((failed + 1))
		echo "FAIL $page"
		printf '  %s\n' "${problems[@]}"
	fi
done

if [ ${#pages[@]} -eq 0 ]; then
	echo "error: no *.1 or *.5 page in '$mandir'" >&2
fi
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ] && [ ${#pages[@]} -gt 0 ]
