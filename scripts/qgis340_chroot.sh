#!/bin/bash
# Runs the QGIS-facing tests on QGIS 3.40 LTR (Debian trixie's packages) in a debootstrap chroot.
#
#   scripts/qgis340_chroot.sh ensure            create or update the chroot (cached, see CHROOT)
#   scripts/qgis340_chroot.sh test [ARGS...]    ensure, then run pytest inside on the QGIS-facing tests
#   scripts/qgis340_chroot.sh shell             a shell inside, with the checkout mounted
#   scripts/qgis340_chroot.sh run CMD...        one command inside, likewise
#
# The chroot lives outside the repo (default /var/cache/terrain-sketch/trixie, override with
# TERRAIN_SKETCH_CHROOT) so a fresh clone reuses it; it is built once, under a lock, into a
# ".partial" folder that is renamed only when complete, so an interrupted build never counts as
# done.  The checkout and ../shared are bind-mounted at their own absolute paths (the
# build/pkg/terrain_sketch symlink then means the same thing inside and out) in a private mount
# namespace, so no mount outlives the run.
#
# Exit status 77 means "could not provide QGIS 3.40 here" (not root, no debootstrap, no mirror,
# build timed out): make test reports it and carries on with the host's QGIS; anything else is the
# status of pytest.
set -euo pipefail

SKIP=77
CHROOT=${TERRAIN_SKETCH_CHROOT:-/var/cache/terrain-sketch/trixie}
SUITE=trixie
# Bounded so CI (90 minutes for everything) cannot hang here: a first build takes ~10-20 min.
BUILD_TIMEOUT=${TERRAIN_SKETCH_CHROOT_TIMEOUT:-2400}
PACKAGES=(qgis python3-qgis qgis-providers gdal-bin python3-gdal python3-numpy python3-numba
          python3-pytest python3-hypothesis python3-matplotlib python3-plotly locales-all make
          ffmpeg)
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)
SHARED=$(dirname "$REPO")/shared

say() { echo "qgis340_chroot: $*" >&2; }
skip() { say "SKIPPED QGIS 3.40 tests: $*"; exit "$SKIP"; }

# The Debian mirror apt already uses here (deb.debian.org unless sources say otherwise).
debian_mirror() {
    local url
    url=$(grep -hsoE '^[[:space:]]*(URIs:|deb)[[:space:]]+https?://[^[:space:]]+/debian/?([[:space:]]|$)' \
            /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources \
          | awk '{print $2}' | head -n1 || true)
    echo "${url:-http://deb.debian.org/debian}"
}

packages_stamp() { printf '%s\n' "${PACKAGES[@]}" | sha256sum | cut -c1-16; }

in_chroot_apt() {  # $1 = root; rest = command, run with /proc and /dev in a private namespace
    local root=$1; shift
    unshare --mount --propagation private bash -euc '
        root=$1; shift
        mount -t proc proc "$root/proc"
        mount --rbind /dev "$root/dev"
        cp -L /etc/resolv.conf "$root/etc/resolv.conf" 2>/dev/null || true
        exec chroot "$root" env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 \
            DEBIAN_FRONTEND=noninteractive "$@"' _ "$root" "$@"
}

install_packages() {  # $1 = root
    in_chroot_apt "$1" apt-get update -q
    in_chroot_apt "$1" apt-get install -y -q --no-install-recommends "${PACKAGES[@]}"
    in_chroot_apt "$1" apt-get clean
    packages_stamp > "$1/.terrain-sketch-packages"
}

build() {
    local mirror partial
    mirror=$(debian_mirror)
    partial="$CHROOT.partial"
    command -v debootstrap >/dev/null || {
        say "installing debootstrap"
        { apt-get install -y -q debootstrap || { apt-get update -q && apt-get install -y -q debootstrap; }; } >&2 \
            || skip "debootstrap is not installed and could not be installed"
    }
    rm -rf "$partial"
    mkdir -p "$(dirname "$CHROOT")"
    say "debootstrap $SUITE from $mirror into $partial (first use only; ~10-20 min)"
    debootstrap --variant=minbase --components=main \
        --keyring=/usr/share/keyrings/debian-archive-keyring.gpg "$SUITE" "$partial" "$mirror" >&2 \
        || skip "debootstrap $SUITE from $mirror failed (see $partial/debootstrap/debootstrap.log)"
    echo "deb $mirror $SUITE main" > "$partial/etc/apt/sources.list"
    say "installing ${PACKAGES[*]}"
    install_packages "$partial" >&2 || skip "apt-get install in the $SUITE chroot failed"
    mv "$partial" "$CHROOT"
}

ensure() {
    [ "$(id -u)" = 0 ] || skip "needs root (debootstrap, chroot, mount)"
    command -v unshare >/dev/null || skip "unshare (util-linux) is missing"
    mkdir -p "$(dirname "$CHROOT")"
    exec 9>"$CHROOT.lock"
    flock 9   # one builder at a time; the others wait, then find it built
    # The steps run under timeout(1) in a child bash, which needs the functions and settings.
    export -f build install_packages in_chroot_apt debian_mirror packages_stamp say skip
    export CHROOT SUITE SKIP PACKAGES_LIST="${PACKAGES[*]}"
    local rc=0
    if [ ! -d "$CHROOT" ]; then  # only a finished build is ever renamed to $CHROOT
        timeout "$BUILD_TIMEOUT" bash -c 'PACKAGES=($PACKAGES_LIST); build' || rc=$?
    elif [ "$(cat "$CHROOT/.terrain-sketch-packages" 2>/dev/null)" != "$(packages_stamp)" ]; then
        say "the package list changed: installing into the chroot"
        timeout "$BUILD_TIMEOUT" bash -c 'PACKAGES=($PACKAGES_LIST); install_packages "$CHROOT"' >&2 \
            || rc=$?
    fi
    [ "$rc" = 124 ] && skip "preparing the chroot took over ${BUILD_TIMEOUT}s"
    [ "$rc" = 0 ] || skip "preparing the chroot failed (status $rc)"
    exec 9>&-
}

enter() {  # command... : run inside the chroot with the checkout and ../shared mounted
    unshare --mount --propagation private bash -euc '
        root=$1 repo=$2 shared=$3; shift 3
        mount -t proc proc "$root/proc"
        mount --rbind /dev "$root/dev"
        mount -t tmpfs tmpfs "$root/tmp"
        mkdir -p "$root$repo"
        mount --bind "$repo" "$root$repo"
        if [ -d "$shared" ]; then mkdir -p "$root$shared"; mount --bind -o ro "$shared" "$root$shared"; fi
        exec chroot "$root" env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/tmp LANG=C.UTF-8 \
            QT_QPA_PLATFORM=offscreen PYTHONDONTWRITEBYTECODE=1 bash -c "cd \"\$0\" && exec \"\$@\"" "$repo" "$@"' \
        _ "$CHROOT" "$REPO" "$SHARED" "$@"
}

# The tests that talk to QGIS (the rest is pure NumPy and runs on the host's interpreter),
# and those of forking, whose rules change with Python's version (3.13 there, 3.11 here).
qgis_test_files() {
    (cd "$REPO" && grep -lE 'qgis_process|terrain_sketch_provider|qgis_processing|qgis_app|from qgis|import qgis' test/test_*.py
     echo test/test_forking.py)
}

case "${1:-test}" in
    ensure) ensure ;;
    shell) ensure; enter bash ;;
    run) shift; ensure; enter "$@" ;;
    test)
        shift || true
        ensure
        mapfile -t files < <(qgis_test_files)
        say "$(enter qgis_process --version 2>/dev/null | grep -m1 -i "^QGIS" || echo "QGIS ?") in $CHROOT"
        enter python3 -m pytest -p no:cacheprovider -o addopts=-ra "${files[@]}" "$@" ;;
    *) echo "usage: $0 ensure|test [pytest args]|shell" >&2; exit 2 ;;
esac
