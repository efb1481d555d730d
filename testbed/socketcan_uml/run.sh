#!/usr/bin/env bash
# run.sh CMD [ARG...] - run CMD inside a User-Mode Linux guest that has a
# SocketCAN vcan0 (CAN FD capable: mtu 72).
#
# The guest's root is the host's / (hostfs), so CMD sees the same files, the
# same venv and the same cwd; it gets the caller's environment.  CMD's stdout
# and stderr are streamed to run.sh's stdout and stderr and saved in the run
# dir (stdout, stderr, rc, console.log).  run.sh exits with CMD's exit code, or
# 125 (with a one-line reason on stderr) if the guest failed, 124 on timeout.
#
# Environment:
#   GRADNAV_UML_DIR           cache dir prepared by fetch.sh (run automatically)
#   GRADNAV_UML_TIMEOUT       seconds for the whole run (default 1800)
#   GRADNAV_UML_BOOT_TIMEOUT  seconds until the guest must be up (default 60)
#   GRADNAV_UML_MEM           guest memory (default 512M)
#   GRADNAV_UML_IFACES        vcan interfaces to create (default "vcan0")
#   GRADNAV_UML_TXQLEN        their txqueuelen (default 1000)
#   GRADNAV_UML_RMEM          guest net.core.rmem_default/rmem_max in bytes
#                             (default 8388608; 0 keeps the kernel's 212992)
#   GRADNAV_UML_SECCOMP       UML seccomp=on|auto|off (default auto: seccomp
#                             instead of ptrace when the host allows; ~1.5x faster)
#   GRADNAV_UML_RUN_DIR       put the run's files here (kept); default: a fresh
#                             dir under /tmp, removed on success
#   GRADNAV_UML_KEEP=1        keep the fresh run dir
set -uo pipefail
ME=run.sh
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
R=
# one-line reason on stderr, also kept in $R/failure for callers
report() {
    echo "$ME: $*" >&2
    [ -n "$R" ] && [ -d "$R" ] && echo "$*" >"$R/failure"
}
die() { report "$@"; exit 125; }

[ $# -gt 0 ] || die "usage: run.sh CMD [ARG...]"
[ "$1" = -- ] && shift

CACHE=$(bash "$HERE/fetch.sh" | tail -n1) || die "fetch.sh failed (see above)"
# shellcheck source=/dev/null
. "$CACHE/READY" || die "cannot read $CACHE/READY"
UML=$CACHE/linux.uml
TIMEOUT=${GRADNAV_UML_TIMEOUT:-1800}
BOOT_TIMEOUT=${GRADNAV_UML_BOOT_TIMEOUT:-60}
MEM=${GRADNAV_UML_MEM:-512M}
IFACES=${GRADNAV_UML_IFACES:-vcan0}
TXQLEN=${GRADNAV_UML_TXQLEN:-1000}
RMEM=${GRADNAV_UML_RMEM:-8388608}
SECCOMP=${GRADNAV_UML_SECCOMP:-auto}

KEEP=${GRADNAV_UML_KEEP:-0}
if [ -n "${GRADNAV_UML_RUN_DIR:-}" ]; then
    R=$GRADNAV_UML_RUN_DIR
    mkdir -p "$R" || die "cannot create run dir $R"
    R=$(cd "$R" && pwd)
    rm -f "$R"/{booted,rc,error,failure,stdout,stderr,console.log,timing}
    KEEP=1
else
    R=$(mktemp -d /tmp/gradnav-uml.XXXXXX) || die "cannot create a run dir under /tmp"
fi
case $R in *[[:space:]]*) die "run dir path must not contain whitespace: $R" ;; esac

printf '%s\0' "$@" >"$R/argv0"
env -0 >"$R/env0"
pwd >"$R/cwd"
cp "$HERE/uml-init.sh" "$R/init" && chmod +x "$R/init" || die "cannot copy uml-init.sh into $R"

UPID=
cleanup() {
    [ -n "$UPID" ] && kill -TERM "$UPID" 2>/dev/null
    [ "$KEEP" = 1 ] || rm -rf "$R"
}
trap 'cleanup; exit 130' INT
trap 'cleanup; exit 143' TERM

# fd 3/4: the caller's stdout/stderr, wired to the guest's tty1/tty2.
exec 3>&1 4>&2
t0=$(date +%s.%N)
# UML puts its memory file in $TMPDIR (else /dev/shm): keep it off disk.
env -u TMPDIR -u TMP -u TEMP timeout -k 10 "$TIMEOUT" "$UML" \
    mem="$MEM" ${SECCOMP:+seccomp=$SECCOMP} rootfstype=hostfs rootflags=/ rw init="$R/init" \
    con=null ssl=null con0=null,fd:5 con1=null,fd:3 con2=null,fd:4 \
    GRADNAV_UML_RUNDIR="$R" GRADNAV_UML_MODDIR="$GRADNAV_UML_MODDIR" \
    GRADNAV_UML_IFACES="$IFACES" GRADNAV_UML_TXQLEN="$TXQLEN" GRADNAV_UML_RMEM="$RMEM" \
    5>>"$R/console.log" </dev/null >>"$R/console.log" 2>&1 &
UPID=$!

boot_timed_out=0
while [ ! -e "$R/booted" ] && kill -0 "$UPID" 2>/dev/null; do
    if awk -v t0="$t0" -v now="$(date +%s.%N)" -v lim="$BOOT_TIMEOUT" 'BEGIN{exit !(now-t0>lim)}'; then
        boot_timed_out=1
        kill -TERM "$UPID" 2>/dev/null
        break
    fi
    sleep 0.05
done
if [ -e "$R/booted" ]; then
    boot_s=$(awk -v t0="$t0" -v now="$(date +%s.%N)" 'BEGIN{printf "%.2f", now-t0}')
    echo "boot_seconds=$boot_s" >"$R/timing"
fi
wait "$UPID"
urc=$?
UPID=
exec 3>&- 4>&-

tail_console() {
    grep -v -E '^(epollctl add err|\s*$)' "$R/console.log" 2>/dev/null | tail -n 3 | tr -s '\t\n' '  ' | cut -c1-300
}
if [ -s "$R/rc" ]; then
    rc=$(cat "$R/rc")
    [ "$KEEP" = 1 ] || rm -rf "$R"
    exit "$rc"
fi
KEEP=1
if [ -s "$R/error" ]; then
    report "UML guest setup failed: $(head -n1 "$R/error") (run dir $R)"
    exit 125
elif [ "$boot_timed_out" = 1 ]; then
    report "UML guest did not boot within ${BOOT_TIMEOUT}s; console: $(tail_console) (run dir $R)"
    exit 125
elif [ "$urc" = 124 ] || [ "$urc" = 137 ]; then
    if [ -e "$R/booted" ]; then
        report "command timed out after ${TIMEOUT}s inside UML (run dir $R)"
    else
        report "UML boot timed out after ${TIMEOUT}s; console: $(tail_console) (run dir $R)"
    fi
    exit 124
elif [ -e "$R/booted" ]; then
    report "UML guest died while running the command (linux.uml exit $urc); console: $(tail_console) (run dir $R)"
    exit 125
else
    report "UML boot failed (linux.uml exit $urc); console: $(tail_console) (run dir $R)"
    exit 125
fi
