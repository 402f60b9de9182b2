#!/usr/bin/env bash
# A one-node Slurm cluster on this machine (munged, slurmctld and slurmd on localhost, all state
# in DIR), to try the sweep scripts and for the Slurm test; Debian's packages `slurm-wlm` and
# `munge` provide the daemons.
#
#   scripts/slurm/local-cluster.sh start DIR     # then: export SLURM_CONF=DIR/slurm.conf
#   scripts/slurm/local-cluster.sh stop DIR
#
# Ports 16817/16818 (PORT_BASE to change them). Exit 3 with the reason where a daemon is not
# installed or does not come up.
set -euo pipefail
cmd=${1:?usage: $0 start|stop DIR}
dir=$(mkdir -p "${2:?usage: $0 start|stop DIR}" && cd "$2" && pwd)
base=${PORT_BASE:-16817}
stop() {
  for p in slurmd slurmctld; do
    [ -f "$dir/$p.pid" ] && kill "$(cat "$dir/$p.pid")" 2>/dev/null || true
  done
  [ -f "$dir/munge/munged.pid" ] && kill "$(cat "$dir/munge/munged.pid")" 2>/dev/null || true
  sleep 1
}
if [ "$cmd" = stop ]; then
  stop
  exit 0
fi
for b in munged slurmctld slurmd sbatch sinfo; do
  if ! command -v "$b" >/dev/null && [ ! -x "/usr/sbin/$b" ]; then
    echo "not installed: $b (apt-get install slurm-wlm munge)" >&2
    exit 3
  fi
done
export PATH="$PATH:/usr/sbin"
host=$(hostname)
mkdir -p "$dir/munge" "$dir/state" "$dir/spool" "$dir/log"
chmod 700 "$dir/munge"
chmod 755 "$dir"
if [ ! -f "$dir/munge/munge.key" ]; then
  dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 2>/dev/null
  chmod 400 "$dir/munge/munge.key"
fi
munged -f --socket="$dir/munge/munge.socket" --key-file="$dir/munge/munge.key" \
  --log-file="$dir/log/munged.log" --pid-file="$dir/munge/munged.pid" \
  --seed-file="$dir/munge/munged.seed" || { echo "munged did not start (see $dir/log/munged.log)" >&2; exit 3; }
user=$(id -un)
cpus=$(nproc)
cat >"$dir/slurm.conf" <<CONF
ClusterName=drillprobe
SlurmctldHost=$host(127.0.0.1)
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
SlurmctldPort=$base
SlurmdPort=$((base + 1))
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
ReturnToService=2
KillWait=5
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$dir/slurm.conf"
slurmctld -f "$SLURM_CONF" || { echo "slurmctld did not start (see $dir/log/slurmctld.log)" >&2; stop; exit 3; }
slurmd -f "$SLURM_CONF" || { echo "slurmd did not start (see $dir/log/slurmd.log)" >&2; stop; exit 3; }
for _ in $(seq 1 30); do
  if sinfo -h -o %t 2>/dev/null | grep -q idle; then
    echo "$SLURM_CONF"
    exit 0
  fi
  sleep 1
done
echo "the node did not come up idle in 30 s (see $dir/log/)" >&2
stop
exit 3
