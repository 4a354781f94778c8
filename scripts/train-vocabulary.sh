#!/usr/bin/env bash
# Trains xmap's default place vocabulary from real photographs in Debian's visp-images-data,
# none of which any test or benchmark evaluates on (see doc/vocabulary.md).
#
# Usage: scripts/train-vocabulary.sh XMAP OUTPUT    train with the xmap binary XMAP
#        scripts/train-vocabulary.sh --list         print the training images, one a line
# Exits 1 when an image is missing (install visp-images-data: scripts/install-deps.sh), else
# with xmap's exit status. OUTPUT is written atomically by xmap; nothing is left on failure.
set -eu

visp=/usr/share/visp-images-data/ViSP-images

# Left out on purpose: ViSP-images/cube/* and video/cube.mpeg (the cube sequence evaluation
# uses), synthetic renders (AprilTag/benchmark, mbt-depth/Castle-simu), plain drawings (circle,
# ellipse, mire, warp, Gaussian-filter: copies of Klimt), and repeats of one file in other formats.
images() {
	echo "$visp/Klimt/Klimt.ppm"
	echo "$visp/Solvay/Solvay_conference_1927_Version2_1024x705.png"
	echo "$visp/Solvay/Solvay_conference_1927_Version2_1280x881.png"
	echo "$visp/Solvay/Solvay_conference_1927_Version2_2126x1463.png"
	echo "$visp/AprilTag/AprilTag.pgm"
	echo "$visp/mbt-depth/castel/chateau.ppm"
	# A hand-held camera around a model castle: 30 frames.
	for i in $(seq 0 29); do printf '%s/mbt-depth/castel/castel/image_%04d.pgm\n' "$visp" "$i"; done
	# A textured box on a desk, every 4th of 218 frames.
	for i in $(seq 0 4 217); do printf '%s/mbt/cube/image%04d.pgm\n' "$visp" "$i"; done
	# A target before a street window, every 4th of 501 frames.
	for i in $(seq 1 4 501); do printf '%s/mire-2/image.%04d.pgm\n' "$visp" "$i"; done
}

if [ $# -eq 1 ] && [ "$1" = --list ]; then
	images
	exit 0
fi
if [ $# -ne 2 ]; then
	echo "usage: scripts/train-vocabulary.sh XMAP OUTPUT | --list" >&2
	exit 2
fi
xmap=$1
output=$2

list=()
while IFS= read -r f; do
	if [ ! -r "$f" ]; then
		echo "error: training image '$f' is missing: install visp-images-data (scripts/install-deps.sh)" >&2
		exit 1
	fi
	list+=("$f")
done < <(images)

mkdir -p "$(dirname "$output")"
exec "$xmap" vocab train "${list[@]}" -o "$output" --k 10 --levels 4 --seed 1 --features 1000
