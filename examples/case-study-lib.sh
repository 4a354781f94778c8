# Sourced by examples/case-study-N.sh: what every case study takes on its command line.
#
#   case_study NAME DEFAULT_OUT [--to] -- "$@"
#
# sets `fleet` to fleets/NAME.yaml (fleets/NAME-reduced.yaml with --reduced), `reduced` (0 or
# 1), `out` (the one operand, else DEFAULT_OUT), `to` (--to N, where the study allows it) and
# `xmap` (XMAP, else xmap on PATH). A bad option exits 129 with the usage.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[1]}")" && pwd)
xmap=${XMAP:-xmap}
case_study() {
	local name=$1 allow_to=
	out=$2
	shift 2
	if [ "$1" = --to ]; then allow_to=1; shift; fi
	shift # --
	fleet=$here/fleets/$name.yaml reduced=0 to=
	local usage="usage: $(basename "${BASH_SOURCE[2]:-$0}") [--reduced]${allow_to:+ [--to N]} [OUT]"
	while [ $# -gt 0 ]; do
		case $1 in
		--reduced) fleet=$here/fleets/$name-reduced.yaml reduced=1 ;;
		--to) [ -n "$allow_to" ] && [ $# -ge 2 ] || { echo "$usage" >&2; exit 129; }
			to=$2; shift ;;
		-*) echo "$usage" >&2; exit 129 ;;
		*) out=$1 ;;
		esac
		shift
	done
}
