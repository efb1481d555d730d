#!/bin/bash
# uml-init.sh - PID 1 inside the User-Mode Linux guest started by run.sh.
#
# The guest's root is the host's / (hostfs).  Kernel command line parameters
# arrive as environment variables: GRADNAV_UML_RUNDIR (host dir with argv0,
# env0, cwd; results go there too), GRADNAV_UML_MODDIR, GRADNAV_UML_IFACES,
# GRADNAV_UML_TXQLEN.  Writes booted, rc, stdout, stderr, error into RUNDIR,
# then powers the guest off.  Never exits on its own: PID 1 exiting panics.
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
R=${GRADNAV_UML_RUNDIR:?}
MODDIR=${GRADNAV_UML_MODDIR:?}
IFACES=${GRADNAV_UML_IFACES:-vcan0}
TXQLEN=${GRADNAV_UML_TXQLEN:-1000}
RMEM=${GRADNAV_UML_RMEM:-8388608}
KVER=$(uname -r)

halt_now() {
    sync
    poweroff -f >/dev/null 2>&1
    halt -f -p >/dev/null 2>&1
    echo o >/proc/sysrq-trigger 2>/dev/null
    sleep 5
    exit 1
}
fail() {
    echo "$*" >"$R/error"
    echo "uml-init: $*"
    halt_now
}
trap halt_now EXIT

mount -t proc proc /proc || fail "guest: cannot mount /proc"
mount -t sysfs sysfs /sys || fail "guest: cannot mount /sys"
mountpoint -q /dev || mount -t devtmpfs devtmpfs /dev || fail "guest: cannot mount /dev"
mkdir -p /dev/pts /dev/shm
mount -t devpts devpts /dev/pts -o gid=5,mode=620,ptmxmode=666 || fail "guest: cannot mount /dev/pts"
mount -t tmpfs tmpfs /dev/shm -o mode=1777 || fail "guest: cannot mount /dev/shm"
mount -t tmpfs tmpfs /run -o mode=755 || fail "guest: cannot mount /run"
[ -d /sys/fs/cgroup ] && mount -t cgroup2 cgroup2 /sys/fs/cgroup 2>/dev/null
# Make the UML modules visible at /lib/modules/$KVER so modprobe works in the guest
# (/lib is a link to /usr/lib on merged-/usr systems, its own folder on others).
# Container images may have neither: the empty mount point is then made on the host's
# root (this guest's hostfs), the one trace the guest leaves there.
MODROOT=$(readlink -f /lib/modules)
mkdir -p "$MODROOT" 2>/dev/null
mount -t tmpfs tmpfs "$MODROOT" -o mode=755 2>/dev/null \
    && ln -s "$MODDIR" "$MODROOT/$KVER"

# CAN modules, in dependency order (modules.dep): can <- can-raw, can-bcm; can-dev <- vcan
for m in net/can/can net/can/can-raw net/can/can-bcm net/can/can-gw \
         drivers/net/can/dev/can-dev drivers/net/can/vcan drivers/net/can/vxcan; do
    f=$(ls "$MODDIR/kernel/$m.ko"* 2>/dev/null | head -n1)
    name=${m##*/}
    grep -q "^${name//-/_} " /proc/modules && continue
    if [ -z "$f" ] || ! out=$(insmod "$f" 2>&1); then
        case $name in
        can | can-raw | can-dev | vcan) fail "guest: cannot load kernel module $name: ${out:-not found in $MODDIR}" ;;
        esac
    fi
done

ip link set lo up || fail "guest: cannot bring up lo"
# A CAN socket's receive queue holds only ~300 frames at the default 208 KiB;
# the guest is slow (one CPU, ptraced syscalls), so give receivers room.
if [ "$RMEM" != 0 ]; then
    echo "$RMEM" >/proc/sys/net/core/rmem_max && echo "$RMEM" >/proc/sys/net/core/rmem_default \
        || fail "guest: cannot set net.core.rmem_default=$RMEM"
fi
for ifc in $IFACES; do
    ip link add dev "$ifc" type vcan 2>&1 || fail "guest: ip link add dev $ifc type vcan failed"
    ip link set "$ifc" mtu 72 || fail "guest: ip link set $ifc mtu 72 (CAN FD) failed"
    ip link set "$ifc" txqueuelen "$TXQLEN" || fail "guest: ip link set $ifc txqueuelen $TXQLEN failed"
    ip link set up "$ifc" || fail "guest: ip link set up $ifc failed"
done

for t in /dev/tty1 /dev/tty2; do
    stty -F "$t" raw -echo 2>/dev/null
done
read -r up _ </proc/uptime
echo "$up" >"$R/booted"

# ----------------------------------------------------------- run the command
mapfile -d '' -t ARGV <"$R/argv0" || fail "guest: cannot read $R/argv0"
mapfile -d '' -t ENVV <"$R/env0" || fail "guest: cannot read $R/env0"
CWD=$(cat "$R/cwd")
[ ${#ARGV[@]} -gt 0 ] || fail "guest: empty command"

mkfifo /run/gradnav-out /run/gradnav-err || fail "guest: cannot mkfifo in /run"
tee "$R/stdout" </run/gradnav-out >/dev/tty1 &
t1=$!
tee "$R/stderr" </run/gradnav-err >/dev/tty2 &
t2=$!
(
    # the caller's environment, exactly
    for v in $(compgen -e); do unset "$v" 2>/dev/null; done
    for kv in "${ENVV[@]}"; do export "${kv?}" 2>/dev/null; done
    export GRADNAV_UML_GUEST=1
    cd "$CWD" 2>/dev/null || cd /
    exec "${ARGV[@]}"
) </dev/null >/run/gradnav-out 2>/run/gradnav-err
rc=$?
wait "$t1" "$t2"
echo "$rc" >"$R/rc.tmp" && mv "$R/rc.tmp" "$R/rc"
halt_now
