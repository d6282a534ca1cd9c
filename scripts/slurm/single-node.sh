#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the tests (root; Debian's packages; no
# systemd). `single-node.sh start` installs slurmctld, slurmd, slurm-client and munge if
# missing, writes /etc/slurm/slurm.conf, starts the three daemons detached and waits for the
# node to be idle; `single-node.sh stop` cancels every job and stops exactly the daemons it
# started. State, logs and pid files go to $USF_SLURM_DIR (default /tmp/usf-slurm).
#
# What it works around: munged refuses root (setpriv execs, so $! is munged's pid), /run/munge
# is systemd's to create, the node is named localhost whatever the hostname, and without
# batch_sched_delay=0 each array wave waits ~3 s. No accounting, so no sacct.
set -euo pipefail
D=${USF_SLURM_DIR:-/tmp/usf-slurm}
alive() { [ -s "$D/run/$1.pid" ] && kill -0 "$(cat "$D/run/$1.pid")" 2>/dev/null; }

start() {
  for d in munged slurmctld slurmd; do
    alive $d && { echo "single-node.sh: $d already runs; stop first" >&2; exit 1; }
  done
  local t0 t1
  t0=$(date +%s.%N)
  if ! command -v slurmctld > /dev/null || ! command -v slurmd > /dev/null ||
     ! command -v sbatch > /dev/null || ! command -v munged > /dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get -o DPkg::Lock::Timeout=600 update -qq
    apt-get -o DPkg::Lock::Timeout=600 install -y -qq --no-install-recommends \
      slurmctld slurmd slurm-client munge > /dev/null
  fi
  t1=$(date +%s.%N)
  awk -v a="$t0" -v b="$t1" 'BEGIN { printf "single-node.sh: install %.1f s\n", b - a }'
  mkdir -p "$D"/run "$D"/log "$D"/state/ctld "$D"/state/d
  rm -rf "${D:?}"/state/ctld/* "${D:?}"/state/d/* "${D:?}"/log/*
  [ -s /etc/munge/munge.key ] || dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=128 status=none
  chown munge:munge /etc/munge/munge.key && chmod 0400 /etc/munge/munge.key
  install -d -o munge -g munge -m 0755 /run/munge
  install -d -o munge -g munge -m 0700 /var/lib/munge /var/log/munge
  rm -f /run/munge/munge.socket.2 /run/munge/munge.socket.2.lock
  mkdir -p /etc/slurm
  cat > /etc/slurm/slurm.conf << CONF
# written by usf's scripts/slurm/single-node.sh
ClusterName=usf-test
SlurmctldHost=localhost
SlurmUser=root
AuthType=auth/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerParameters=batch_sched_delay=0
MailProg=/bin/true
ReturnToService=2
StateSaveLocation=$D/state/ctld
SlurmdSpoolDir=$D/state/d
SlurmctldPidFile=$D/run/slurmctld.pidfile
SlurmdPidFile=$D/run/slurmd.pidfile
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
  launch() { local n=$1; shift; setsid "$@" > "$D/log/$n.out" 2>&1 < /dev/null & echo $! > "$D/run/$n.pid"; }
  launch munged setpriv --reuid=munge --regid=munge --init-groups -- /usr/sbin/munged -F
  for _ in $(seq 100); do munge -n < /dev/null 2> /dev/null | unmunge > /dev/null 2>&1 && break; sleep 0.1; done
  munge -n < /dev/null | unmunge > /dev/null || { cat "$D/log/munged.out"; exit 1; }
  launch slurmctld /usr/sbin/slurmctld -D
  launch slurmd /usr/sbin/slurmd -D -N localhost
  for _ in $(seq 300); do
    if [ "$(sinfo -h -N -n localhost -o %t 2> /dev/null || true)" = idle ]; then
      awk -v a="$t1" -v b="$(date +%s.%N)" 'BEGIN { printf "single-node.sh: start %.1f s\n", b - a }'
      return 0
    fi
    for d in munged slurmctld slurmd; do
      alive $d || { echo "$d died:"; tail -20 "$D/log/$d.out"; exit 1; }
    done
    sleep 0.2
  done
  echo "single-node.sh: the node is not idle after 60 s"; tail -20 "$D"/log/*.log; exit 1
}

stop() {
  if alive slurmctld; then
    jobs=$(squeue -h -o %A 2> /dev/null | tr '\n' ' ')
    if [ -n "${jobs// /}" ]; then
      # shellcheck disable=SC2086
      scancel $jobs 2> /dev/null || true
      for _ in $(seq 50); do [ -z "$(squeue -h -o %A 2> /dev/null)" ] && break; sleep 0.2; done
    fi
  fi
  for d in slurmd slurmctld munged; do
    alive $d || { rm -f "$D/run/$d.pid"; continue; }
    pid=$(cat "$D/run/$d.pid")
    kill -TERM "$pid"
    for _ in $(seq 50); do kill -0 "$pid" 2> /dev/null || break; sleep 0.1; done
    kill -0 "$pid" 2> /dev/null && kill -KILL "$pid"
    rm -f "$D/run/$d.pid"
  done
}

case ${1:-} in
  start) start ;;
  stop) stop ;;
  *) echo "usage: single-node.sh start|stop" >&2; exit 2 ;;
esac
