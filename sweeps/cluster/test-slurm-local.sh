#!/usr/bin/env bash
# Runs the smoke sweep as a real Slurm array on this machine and checks that the dataset equals a
# local `--jobs 2` run's (run_id and every metric column, bit for bit).
#
#   sudo sweeps/cluster/test-slurm-local.sh        # from the repository root; needs root
#
# Installs Debian's slurm-wlm and munge with apt when missing, writes a minimal single-node
# /etc/slurm/slurm.conf (only if none exists), starts munged, slurmctld and slurmd on localhost
# when they are not running (and stops what it started), submits
# `sbatch --array=0-2 sweeps/cluster/slurm-array.sh sweeps/smoke.toml DIR`, waits for the array
# and its finalize job, and compares. Not part of `cargo test` (root, daemons, minutes).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$(pwd)
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
export FORMATION=${FORMATION:-$TARGET/release/formation}
SHARDS=${SHARDS:-3}

say() { echo "== $*"; }

if [ "$(id -u)" != 0 ]; then
    echo "error: run as root (apt, munged, slurmctld, slurmd)" >&2
    exit 2
fi

say "building formation"
cargo build --release --bin formation
[ -x "$FORMATION" ] || { echo "error: no binary at $FORMATION" >&2; exit 2; }

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
    say "installing slurm-wlm and munge"
    apt-get update -q
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge
fi

started=()
# Stops what this script started, newest first (slurm needs munge to accept the shutdown), by
# the daemons' own pid files.
stop_pidfile() {
    local pid
    pid=$(cat "$1" 2>/dev/null || true)
    if [ -n "$pid" ]; then kill "$pid" 2>/dev/null || true; fi
}
cleanup() {
    local i
    for ((i = ${#started[@]} - 1; i >= 0; i--)); do
        case ${started[$i]} in
            slurm)
                scontrol shutdown >/dev/null 2>&1 || true
                sleep 2
                stop_pidfile /run/slurmd.pid
                stop_pidfile /run/slurmctld.pid
                ;;
            munge) stop_pidfile /run/munge/munged.pid ;;
        esac
    done
}
trap '[ ${#started[@]} -eq 0 ] || cleanup' EXIT

# munge: a key, then the daemon as the munge user.
if [ ! -s /etc/munge/munge.key ]; then
    say "creating a munge key"
    if command -v mungekey >/dev/null; then mungekey --create --force; else
        dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null; fi
    chown munge:munge /etc/munge/munge.key
    chmod 400 /etc/munge/munge.key
fi
if ! munge -n >/dev/null 2>&1; then
    say "starting munged"
    mkdir -p /run/munge /var/log/munge /var/lib/munge
    chown munge:munge /run/munge /var/log/munge /var/lib/munge
    runuser -u munge -- /usr/sbin/munged
    started+=(munge)
    for _ in $(seq 20); do munge -n >/dev/null 2>&1 && break; sleep 0.5; done
fi

# slurm.conf: one node (this host), one partition.
CONF=/etc/slurm/slurm.conf
if [ ! -f "$CONF" ]; then
    say "writing $CONF"
    mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
    node_line=$(slurmd -C | head -n 1)
    node=$(echo "$node_line" | sed -E 's/^NodeName=([^ ]+).*/\1/')
    cat >"$CONF" <<CONFEOF
ClusterName=formation-local
SlurmctldHost=$node
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
$(echo "$node_line" | sed -E 's/ UpTime=.*//') State=UNKNOWN
PartitionName=local Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONFEOF
fi
node=$(sed -nE 's/^SlurmctldHost=(.*)/\1/p' "$CONF")

if ! scontrol ping 2>/dev/null | grep -q "is UP"; then
    say "starting slurmctld and slurmd"
    slurmctld -i
    slurmd
    started+=(slurm)
    for _ in $(seq 40); do scontrol ping 2>/dev/null | grep -q "is UP" && break; sleep 0.5; done
fi
scontrol update nodename="$node" state=resume >/dev/null 2>&1 || true
for _ in $(seq 40); do
    sinfo -h -N -o '%t' | grep -qE '^(idle|mix|alloc)' && break
    sleep 0.5
done
sinfo

WORK=$(mktemp -d /tmp/formation-slurm-XXXXXX)
REF=$WORK/local
OUT=$WORK/slurm
say "local reference: $FORMATION sweep sweeps/smoke.toml --out $REF --jobs 2"
"$FORMATION" sweep sweeps/smoke.toml --out "$REF" --jobs 2 --quiet || [ $? -eq 1 ]

say "sbatch --array=0-$((SHARDS - 1)) sweeps/cluster/slurm-array.sh sweeps/smoke.toml $OUT"
cd "$WORK"
job=$(sbatch --parsable --array=0-$((SHARDS - 1)) "$ROOT/sweeps/cluster/slurm-array.sh" \
    "$ROOT/sweeps/smoke.toml" "$OUT")
job=${job%%;*}
echo "array job $job"
# Wait for the array and the finalize job it submitted.
for _ in $(seq 600); do
    [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break
    sleep 1
done
cd "$ROOT"
if [ -n "$(squeue -h -o %i)" ]; then
    squeue
    echo "error: jobs still queued after 10 minutes" >&2
    exit 1
fi
echo "-- task and finalize logs:"
tail -n 3 "$WORK"/formation-*.out || true

say "checking $OUT"
[ -f "$OUT/_SUCCESS" ] || { echo "error: no _SUCCESS in $OUT" >&2; exit 1; }
for k in $(seq "$SHARDS"); do
    [ -f "$OUT/manifest-$k-of-$SHARDS.json" ] || { echo "error: no manifest-$k-of-$SHARDS.json" >&2; exit 1; }
done
FORMATION_COMPARE_A=$REF FORMATION_COMPARE_B=$OUT \
    cargo test --release -q -p experiments --test integration -- --ignored --exact sweep::compare_datasets_from_env --nocapture
say "OK: the Slurm array's dataset equals the local --jobs 2 run's ($WORK)"
