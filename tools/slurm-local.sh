#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine, for development and CI
# (`metatamp run SCRIPT --executor slurm`; docs/cluster.md).
#
#   bash tools/slurm-local.sh start    # install if missing, configure, start
#   bash tools/slurm-local.sh status   # what runs, the node's state
#   bash tools/slurm-local.sh stop     # stop exactly what `start` started
#
# Installs Debian's slurm-wlm (22.05) and munge when missing (needs root or
# sudo), writes /etc/slurm/slurm.conf for this host only (127.0.0.1, this
# machine's cores and memory, select/cons_tres, completion records in
# jobcomp/filetxt; no slurmdbd, so no sacct), and starts munged, slurmctld and
# slurmd. No address outside this machine is used. State, logs and the pids of
# what was started live in $METATAMP_SLURM_STATE (default /var/tmp/metatamp-slurm).
# An /etc/slurm/slurm.conf not written by this script is never overwritten.
set -euo pipefail
STATE="${METATAMP_SLURM_STATE:-/var/tmp/metatamp-slurm}"
CONF=/etc/slurm/slurm.conf
MARK="# written by metatamp tools/slurm-local.sh"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

die() { echo "slurm-local: $*" >&2; exit 1; }

install_packages() {
  local need=()
  command -v slurmctld >/dev/null || need+=(slurm-wlm)
  command -v munged >/dev/null || need+=(munge)
  if [ ${#need[@]} -gt 0 ]; then
    echo "slurm-local: installing ${need[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
  fi
}

write_conf() {
  if [ -f "$CONF" ] && ! grep -qF "$MARK" "$CONF"; then
    die "$CONF exists and was not written by this script; not touching it (stop that cluster or move the file)"
  fi
  local host cpus mem
  host="$(hostname -s)"
  cpus="$(nproc)"
  # RealMemory in MiB, less 1 GiB for the system.
  mem=$(( $(awk '/MemTotal/ {print int($2 / 1024)}' /proc/meminfo) - 1024 ))
  $SUDO mkdir -p /etc/slurm "$STATE/ctld" "$STATE/d"
  $SUDO tee "$CONF" >/dev/null <<EOF
$MARK
ClusterName=metatamp-local
SlurmctldHost=${host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/slurmctld.log
SlurmdLogFile=$STATE/slurmd.log
SlurmctldPort=6817
SlurmdPort=6818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
JobCompType=jobcomp/filetxt
JobCompLoc=$STATE/jobcomp.txt
MpiDefault=none
ReturnToService=2
MinJobAge=600
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=${host} NodeAddr=127.0.0.1 CPUs=${cpus} RealMemory=${mem} State=UNKNOWN
PartitionName=local Nodes=${host} Default=YES MaxTime=INFINITE State=UP
EOF
}

running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

start() {
  install_packages
  write_conf
  $SUDO mkdir -p "$STATE"
  # munge: a key made here, for this host only.
  if [ ! -s /etc/munge/munge.key ]; then
    $SUDO dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
  fi
  $SUDO chown munge:munge /etc/munge/munge.key
  $SUDO chmod 400 /etc/munge/munge.key
  $SUDO mkdir -p /run/munge /var/log/munge /var/lib/munge
  $SUDO chown munge:munge /run/munge /var/log/munge /var/lib/munge
  if ! pgrep -x munged >/dev/null; then
    $SUDO -u munge /usr/sbin/munged 2>/dev/null || $SUDO runuser -u munge -- /usr/sbin/munged
    pgrep -x munged | head -1 | $SUDO tee "$STATE/munged.started" >/dev/null
  fi
  if ! running "$STATE/slurmctld.pid"; then
    $SUDO /usr/sbin/slurmctld
    sleep 1
    cp "$STATE/slurmctld.pid" "$STATE/slurmctld.started" 2>/dev/null || true
  fi
  if ! running "$STATE/slurmd.pid"; then
    $SUDO /usr/sbin/slurmd
    sleep 1
    cp "$STATE/slurmd.pid" "$STATE/slurmd.started" 2>/dev/null || true
  fi
  # Wait for the controller and the node.
  for _ in $(seq 1 30); do
    if scontrol ping 2>/dev/null | grep -q "UP" && sinfo -h -o %T 2>/dev/null | grep -qE "idle|mixed|alloc"; then
      echo "slurm-local: up ($(sinfo -h -o '%P %D nodes %c cpus %m MiB %T'))"
      return 0
    fi
    sleep 1
  done
  $SUDO scontrol update nodename="$(hostname -s)" state=resume 2>/dev/null || true
  sleep 2
  if sinfo -h -o %T 2>/dev/null | grep -qE "idle|mixed|alloc"; then
    echo "slurm-local: up ($(sinfo -h -o '%P %D nodes %c cpus %m MiB %T'))"
    return 0
  fi
  die "the cluster did not come up; logs: $STATE/slurmctld.log $STATE/slurmd.log"
}

stop() {
  local any=0
  for d in slurmd slurmctld munged; do
    local f="$STATE/$d.started"
    if [ -f "$f" ]; then
      local pid
      pid="$(cat "$f")"
      if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
        $SUDO kill "$pid" && echo "slurm-local: stopped $d (pid $pid)"
        any=1
      fi
      $SUDO rm -f "$f"
    fi
  done
  [ $any -eq 1 ] || echo "slurm-local: nothing started by this script is running"
}

status() {
  for d in munged slurmctld slurmd; do
    if pgrep -x "$d" >/dev/null; then
      local mine=""
      [ -f "$STATE/$d.started" ] && mine=" (started by this script)"
      echo "$d: running, pid $(pgrep -x "$d" | head -1)$mine"
    else
      echo "$d: not running"
    fi
  done
  if command -v scontrol >/dev/null && scontrol ping >/dev/null 2>&1; then
    scontrol ping | head -1
    sinfo -h -o '%P %D nodes %c cpus %m MiB %T'
  else
    echo "controller: not reachable"
    return 1
  fi
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  status) status ;;
  *) echo "usage: $0 start|stop|status" >&2; exit 2 ;;
esac
