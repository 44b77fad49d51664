#!/bin/bash
# Start a one-node Slurm cluster on localhost (Debian's slurm-wlm and munge), run a small
# sharded sweep through it (job array + dependent merge), and check the merged CSV against an
# unsharded run of the same family.
#
#   sudo experiments/slurm/local_slurm.sh [FAMILY.toml] [N]
#
# Defaults: experiments/slurm/small_family.toml, N = 4 shards. Needs root (apt-get, daemons).
# Writes results/slurm/ (shard CSVs, merged.csv, unsharded.csv, job logs, report.txt).
# `STOP=1` stops the daemons at the end. Run from the repository root.
set -euo pipefail
FAMILY=${1:-experiments/slurm/small_family.toml}
N=${2:-4}
FLAGS=${SWEEP_FLAGS:---domain torus --eps 1e-4 --poses 150 --resolution 128}
OUT=$PWD/results/slurm
BIN=${CUSPIDAL:-$PWD/target/release/cuspidal}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT"
rm -f "$OUT"/*.csv "$OUT"/*.out

# 1. Packages.
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge
fi

# 2. Configuration: one node, this machine's CPUs, no cgroup task plugins, job completion log as text.
CPUS=$(nproc)
MEM=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=local
SlurmctldHost=localhost
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=/var/log/slurm/jobcomp.log
JobAcctGatherType=jobacct_gather/none
MpiDefault=none
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
# (slurm 22.05 has no CgroupPlugin=disabled; without cgroup.conf slurmd loads cgroup/v1 and
# the linuxproc/none plugins above never use it.)

# 3. Daemons (no systemd in containers: start them directly).
if ! pgrep -x munged >/dev/null; then
    [ -s /etc/munge/munge.key ] || mungekey --create 2>/dev/null || dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1
    chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
    chmod 400 /etc/munge/munge.key
    su -s /bin/sh munge -c munged 2>/dev/null || munged --force
fi
pgrep -x slurmctld >/dev/null || slurmctld
pgrep -x slurmd >/dev/null || slurmd -N localhost
for _ in $(seq 60); do
    sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)' && break
    sleep 1
done
scontrol update NodeName=localhost State=RESUME 2>/dev/null || true
echo "== sinfo"
sinfo | tee "$OUT/sinfo.txt"

# 4. The sharded sweep through Slurm.
t0=$(date +%s)
read -r ARRAY MERGE < <(CUSPIDAL=$BIN experiments/slurm/submit.sh "$FAMILY" "$N" "$OUT" $FLAGS)
echo "submitted array job $ARRAY (N = $N) and merge job $MERGE (afterok:$ARRAY)"
squeue | tee "$OUT/squeue.txt"
while squeue -h -j "$ARRAY,$MERGE" 2>/dev/null | grep -q .; do sleep 2; done
t1=$(date +%s)
echo "== jobs finished after $((t1 - t0)) s"
echo "== sacct"
sacct -j "$ARRAY,$MERGE" --format=JobID,JobName,State,ExitCode,Elapsed 2>&1 | tee "$OUT/sacct.txt" || true
echo "== job completion log"
grep -E "JobId=($ARRAY|$MERGE)" /var/log/slurm/jobcomp.log | sed -E 's/ (UserId|GroupId|Partition|NodeList|NodeCnt|ProcCnt|WorkDir|ReservationName|Tres|Account|QOS|WcKey|Cluster|SubmitTime|EligibleTime|DerivedExitCode|ExitCode|StartTime|EndTime)=[^ ]*//g' \
    | tee "$OUT/jobcomp.txt" || true

# 5. Check against an unsharded run.
# shellcheck disable=SC2086
"$BIN" sweep "$FAMILY" --out "$OUT/unsharded.csv" $FLAGS 2>/dev/null
python3 - "$OUT" <<'PY' | tee "$OUT/report.txt"
import csv, sys
out = sys.argv[1]
def rows(p):
    r = [l for l in csv.reader(open(p)) if l and not l[0].startswith('#')]
    h, body = r[0], r[1:]
    k = h.index('seconds')
    return {int(x[0]): x[:k] + x[k + 1:] for x in body}
m, u = rows(out + '/merged.csv'), rows(out + '/unsharded.csv')
same = m == u
print(f"merged rows {len(m)}, unsharded rows {len(u)}, equal (all columns but seconds): {same}")
sys.exit(0 if same else 1)
PY
if [ "${STOP:-0}" = 1 ]; then
    scontrol shutdown || true
fi
