#!/usr/bin/env bash
# fetch.sh - fetch and prepare a User-Mode Linux kernel with SocketCAN (vcan).
#
# Downloads Debian testing's `user-mode-linux` and `libc6` packages through a
# private apt configuration (the host's apt sources, lists and dpkg state are
# left untouched), extracts both into a cache dir and patches a copy of
# linux.uml to run with that libc.  Host tools that are missing (patchelf,
# iproute2, kmod, can-utils) are installed with apt-get.  Idempotent: once prepared, it
# only checks the cache and exits.  On success it prints the cache dir.
#
# Environment:
#   GRADNAV_UML_DIR     cache dir (default: $HOME/.cache/gradnav-uml)
#   GRADNAV_UML_SUITE   Debian suite to take the kernel and libc from (default: testing)
#   GRADNAV_UML_MIRROR  Debian archive URI (default: the host's own Debian archive URI)
#   GRADNAV_UML_FORCE=1 re-fetch even if the cache is ready
set -uo pipefail

ME=fetch.sh
CACHE=${GRADNAV_UML_DIR:-${HOME:-/root}/.cache/gradnav-uml}
SUITE=${GRADNAV_UML_SUITE:-testing}
STAMP=$CACHE/READY

die() { echo "$ME: $*" >&2; exit 1; }
# last non-empty line of a log, squeezed to one line
reason() {
    grep -E '^(E:|Err|dpkg|patchelf)|^ +[A-Z]' "$1" 2>/dev/null | tail -n 3 | tr -s ' \n' ' ' | cut -c1-400
}

cache_ok() {
    [ -f "$STAMP" ] && [ -x "$CACHE/linux.uml" ] || return 1
    command -v candump >/dev/null 2>&1 && command -v patchelf >/dev/null 2>&1 || return 1
    # shellcheck source=/dev/null
    . "$STAMP" || return 1
    [ -d "${GRADNAV_UML_MODDIR:-/nonexistent}" ] || return 1
    "$CACHE/linux.uml" --version >/dev/null 2>&1
}

mkdir -p "$CACHE" || die "cannot create cache dir $CACHE"
exec 9>"$CACHE/.lock" || die "cannot open lock file $CACHE/.lock"
flock -w 900 9 || die "timed out waiting for another fetch.sh holding $CACHE/.lock"

if [ "${GRADNAV_UML_FORCE:-0}" != 1 ] && cache_ok; then
    echo "$CACHE"
    exit 0
fi
rm -f "$STAMP"

LOG=$CACHE/fetch.log
: >"$LOG"

# ---------------------------------------------------------------- host tools
APT_UPDATED=0
host_apt_update() {
    [ "$APT_UPDATED" = 1 ] && return 0
    apt-get update >>"$LOG" 2>&1 || die "apt-get update failed: $(reason "$LOG")"
    APT_UPDATED=1
}
need_pkgs=()
command -v patchelf >/dev/null 2>&1 || need_pkgs+=(patchelf)
command -v ip >/dev/null 2>&1 || [ -x /usr/sbin/ip ] || need_pkgs+=(iproute2)
command -v insmod >/dev/null 2>&1 || [ -x /usr/sbin/insmod ] || need_pkgs+=(kmod)
# candump/canplayer: the independent consumer the SocketCAN tests check our traffic with.
command -v candump >/dev/null 2>&1 || need_pkgs+=(can-utils)
command -v dpkg-deb >/dev/null 2>&1 || die "dpkg-deb not found: this needs a Debian-based host"
command -v apt-get >/dev/null 2>&1 || die "apt-get not found: this needs a Debian-based host"
if [ ${#need_pkgs[@]} -gt 0 ]; then
    [ "$(id -u)" = 0 ] || die "missing host packages (${need_pkgs[*]}) and not root: run 'apt-get install ${need_pkgs[*]}' as root"
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${need_pkgs[@]}" >>"$LOG" 2>&1; then
        host_apt_update
        DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${need_pkgs[@]}" >>"$LOG" 2>&1 \
            || die "cannot install host packages ${need_pkgs[*]}: $(reason "$LOG")"
    fi
fi

# ---------------------------------------------------------- private apt setup
ARCH=$(dpkg --print-architecture)
host_mirror() {
    # URI of the host's main Debian archive (label "Debian", not Debian-Security)
    apt-cache policy 2>/dev/null | awk '
        /^ *[0-9]+ [a-z]+:\/\// { uri = $2; next }
        /^ *release / && /o=Debian,/ && /l=Debian,/ && uri != "" { print uri; exit }'
}
MIRROR=${GRADNAV_UML_MIRROR:-$(host_mirror)}
if [ -z "$MIRROR" ]; then
    [ "$(id -u)" = 0 ] && host_apt_update
    MIRROR=$(host_mirror)
fi
[ -n "$MIRROR" ] || die "cannot find the host's Debian archive URI in 'apt-cache policy'; set GRADNAV_UML_MIRROR"

KEYRING=/usr/share/keyrings/debian-archive-keyring.gpg
[ -r "$KEYRING" ] || die "missing $KEYRING (package debian-archive-keyring)"

APTD=$CACHE/apt
rm -rf "$APTD"
mkdir -p "$APTD/lists/partial" "$APTD/cache/archives/partial" "$APTD/etc/preferences.d" "$APTD/debs" \
    || die "cannot create $APTD"
echo "deb [arch=$ARCH signed-by=$KEYRING] $MIRROR $SUITE main" >"$APTD/sources.list"
: >"$APTD/status"
APT_OPTS=(
    -o "Dir::Etc::sourcelist=$APTD/sources.list"
    -o "Dir::Etc::sourceparts=-"
    -o "Dir::Etc::preferencesparts=$APTD/etc/preferences.d"
    -o "Dir::State::lists=$APTD/lists"
    -o "Dir::State::status=$APTD/status"
    -o "Dir::Cache=$APTD/cache"
    -o "APT::Architecture=$ARCH"
    -o "APT::Get::List-Cleanup=0"
    -o "APT::Sandbox::User=root"
    -o "Debug::NoLocking=1"
)
apt-get "${APT_OPTS[@]}" update >>"$LOG" 2>&1 \
    || die "cannot read the Debian $SUITE package lists from $MIRROR: $(reason "$LOG")"
if grep -q '^E:' "$LOG" || ! ls "$APTD"/lists/*_Packages* >/dev/null 2>&1; then
    die "cannot read the Debian $SUITE package lists from $MIRROR: $(reason "$LOG")"
fi

for pkg in user-mode-linux libc6; do
    (cd "$APTD/debs" && apt-get "${APT_OPTS[@]}" download "$pkg" >>"$LOG" 2>&1) \
        || die "cannot download $pkg from Debian $SUITE: $(reason "$LOG")"
done
UML_DEB=$(ls "$APTD"/debs/user-mode-linux_*.deb 2>/dev/null | head -n1)
LIBC_DEB=$(ls "$APTD"/debs/libc6_*.deb 2>/dev/null | head -n1)
[ -n "$UML_DEB" ] || die "cannot download user-mode-linux from Debian $SUITE: no .deb after apt-get download"
[ -n "$LIBC_DEB" ] || die "cannot download libc6 from Debian $SUITE: no .deb after apt-get download"

# ------------------------------------------------------------------ extract
ROOT=$CACHE/root
rm -rf "$ROOT" "$CACHE/linux.uml"
mkdir -p "$ROOT"
dpkg-deb -x "$UML_DEB" "$ROOT" >>"$LOG" 2>&1 || die "cannot extract $UML_DEB: $(reason "$LOG")"
dpkg-deb -x "$LIBC_DEB" "$ROOT" >>"$LOG" 2>&1 || die "cannot extract $LIBC_DEB: $(reason "$LOG")"

LIBDIR=$(dirname "$(ls "$ROOT"/usr/lib/*/ld-linux*.so.* "$ROOT"/lib*/ld-linux*.so.* 2>/dev/null | head -n1)")
LDSO=$(ls "$LIBDIR"/ld-linux*.so.* 2>/dev/null | head -n1)
[ -n "$LDSO" ] && [ -e "$LDSO" ] || die "no dynamic loader (ld-linux*.so) found in $LIBC_DEB"
[ -x "$ROOT/usr/bin/linux.uml" ] || die "no usr/bin/linux.uml in $UML_DEB"
MODBASE=$ROOT/usr/lib/uml/modules
KVER=$(ls "$MODBASE" 2>/dev/null | head -n1)
[ -n "$KVER" ] && [ -d "$MODBASE/$KVER" ] || die "no kernel modules under usr/lib/uml/modules in $UML_DEB"
MODDIR=$MODBASE/$KVER
for m in net/can/can.ko net/can/can-raw.ko drivers/net/can/dev/can-dev.ko drivers/net/can/vcan.ko; do
    ls "$MODDIR/kernel/$m"* >/dev/null 2>&1 || die "UML kernel $KVER lacks module $m"
done

cp "$ROOT/usr/bin/linux.uml" "$CACHE/linux.uml.tmp" || die "cannot copy linux.uml"
patchelf --set-interpreter "$LDSO" --set-rpath "$LIBDIR" "$CACHE/linux.uml.tmp" >>"$LOG" 2>&1 \
    || die "patchelf failed on linux.uml: $(reason "$LOG")"
VERSION=$("$CACHE/linux.uml.tmp" --version 2>&1) || die "patched linux.uml does not run: $(echo "$VERSION" | tail -n1)"
mv "$CACHE/linux.uml.tmp" "$CACHE/linux.uml"

UML_PKG_VER=$(dpkg-deb -f "$UML_DEB" Version)
LIBC_PKG_VER=$(dpkg-deb -f "$LIBC_DEB" Version)
rm -rf "$APTD/lists" "$APTD/cache"   # the .debs stay in $APTD/debs
printf 'GRADNAV_UML_KVER=%q\nGRADNAV_UML_MODDIR=%q\nGRADNAV_UML_PKG_VERSION=%q\nGRADNAV_UML_LIBC_VERSION=%q\n' \
    "$KVER" "$MODDIR" "$UML_PKG_VER" "$LIBC_PKG_VER" >"$STAMP.tmp"
mv "$STAMP.tmp" "$STAMP"
echo "$ME: prepared user-mode-linux $UML_PKG_VER (kernel $KVER, libc6 $LIBC_PKG_VER) in $CACHE" >&2
echo "$CACHE"
