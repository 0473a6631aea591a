#!/usr/bin/env bash
# A single-node Slurm on this host, for CI and for trying the sbatch files without a cluster.
#
#   scale/slurm/local-cluster.sh up       install (when missing), configure, start, wait for idle
#   scale/slurm/local-cluster.sh status   daemons, node state and queue; exit 0 only when up
#   scale/slurm/local-cluster.sh env      prints `export SLURM_CONF=...` for eval
#   scale/slurm/local-cluster.sh down     cancel every job, stop the daemons, remove the state
#
# After `up`, point the Slurm commands at it with `eval "$(scale/slurm/local-cluster.sh env)"`.
#
# What it runs: munged, slurmctld and slurmd from Debian's `munge` and `slurm-wlm` packages
# (installed with apt-get when one of the programs is missing), all as root, on localhost.
# Everything lives under one state directory: the generated slurm.conf and cgroup.conf, the
# munge key and socket, the controller's state, slurmd's spool, pid and log files. Nothing
# under /etc is written and no system service is started (the packages' init scripts are held
# back while they install), so `down` leaves the host as it found it apart from the packages.
#
# Made for a container or VM without systemd: no cgroups (proctrack/linuxproc tracks a job's
# processes by parentage, task/none binds nothing), no accounting database; the node's CPUs,
# sockets, cores, threads and memory are those `slurmd -C` reports for this host, and
# select/cons_tres hands out single cores (CR_Core_Memory), so an array of 1-CPU tasks runs
# one task per core, as on a real cluster.
#
# Must run as root (slurmd starts jobs as their submitting user). Idempotent: `up` on a
# running cluster only checks it; `up` over a stale one (daemons gone) starts afresh; `down`
# on nothing does nothing.
#
# Environment:
#   TFSTL_SLURM_DIR       state directory (default /tmp/tfstl-slurm); removed by `down`
#   TFSTL_SLURM_PORT      slurmctld port; slurmd listens on the next one (default 16817, off
#                         Slurm's own 6817/6818 so a system Slurm on the host is left alone)
#   TFSTL_SLURM_TIMEOUT   seconds to wait for each daemon and for the node (default 60)
#   TFSTL_SLURM_APT_TIMEOUT  seconds for apt-get install (default 900)
set -euo pipefail

D=${TFSTL_SLURM_DIR:-/tmp/tfstl-slurm}
PORT=${TFSTL_SLURM_PORT:-16817}
WAIT=${TFSTL_SLURM_TIMEOUT:-60}
APT_WAIT=${TFSTL_SLURM_APT_TIMEOUT:-900}
CONF=$D/etc/slurm.conf
SOCK=$D/munge/munge.socket.2
CLUSTER=tfstl-local
NODE=tfstl-node
PARTITION=local

say() { printf 'local-cluster: %s\n' "$*" >&2; }
die() {
  say "error: $*"
  exit 1
}

case "$D" in
  /*) ;;
  *) die "TFSTL_SLURM_DIR must be an absolute path, not '$D'" ;;
esac
case "$D" in
  / | /tmp | /var | /usr | /etc | /root | /home) die "TFSTL_SLURM_DIR=$D is a system folder" ;;
esac
if ! [[ $PORT =~ ^[0-9]+$ ]] || ((PORT < 1024 || PORT > 65534)); then
  die "TFSTL_SLURM_PORT must be a port number in 1024..65534, not '$PORT'"
fi
if ! [[ $WAIT =~ ^[0-9]+$ ]] || ((WAIT == 0)); then
  die "TFSTL_SLURM_TIMEOUT must be seconds > 0, not '$WAIT'"
fi

export SLURM_CONF=$CONF

# The pid in FILE when that process is alive, else nothing (and status 1).
pid_of() {
  local f=$1 p
  [ -s "$f" ] || return 1
  p=$(head -n 1 "$f")
  [[ $p =~ ^[0-9]+$ ]] && kill -0 "$p" 2>/dev/null || return 1
  echo "$p"
}

# Polls COMMAND... every 0.2 s until it succeeds or SECONDS_LEFT pass; status 1 on timeout.
wait_for() {
  local secs=$1
  shift
  local end=$((SECONDS + secs))
  until "$@" >/dev/null 2>&1; do
    ((SECONDS < end)) || return 1
    sleep 0.2
  done
}

# Shows the last lines of the daemons' logs (for a failed start).
show_logs() {
  local f
  for f in "$D"/log/*.log; do
    [ -s "$f" ] || continue
    say "--- last lines of $f"
    tail -n 15 "$f" >&2
  done
}

have_programs() {
  local p
  for p in munged munge unmunge slurmctld slurmd sbatch squeue sinfo scontrol scancel; do
    command -v "$p" >/dev/null 2>&1 || return 1
  done
}

install_packages() {
  have_programs && return 0
  command -v apt-get >/dev/null 2>&1 \
    || die "munge/slurm are missing and there is no apt-get to install them (install slurm-wlm and munge)"
  say "installing slurm-wlm and munge (apt-get, at most ${APT_WAIT}s)"
  export DEBIAN_FRONTEND=noninteractive
  # The packages' maintainer scripts would start munge and slurm as system services; a
  # policy-rc.d that says "no" (exit 101) keeps them off while they install.
  local policy=/usr/sbin/policy-rc.d made_policy=0
  if [ ! -e "$policy" ]; then
    printf '#!/bin/sh\nexit 101\n' >"$policy"
    chmod 755 "$policy"
    made_policy=1
  fi
  local ok=0
  if ! apt-cache policy slurm-wlm 2>/dev/null | grep -q 'Candidate: [0-9]'; then
    timeout "$APT_WAIT" apt-get update -qq || true
  fi
  timeout "$APT_WAIT" apt-get install -y -qq --no-install-recommends slurm-wlm munge \
    >"${TMPDIR:-/tmp}/tfstl-slurm-apt.log" 2>&1 && ok=1
  [ "$made_policy" = 1 ] && rm -f "$policy"
  if [ "$ok" != 1 ]; then
    tail -n 20 "${TMPDIR:-/tmp}/tfstl-slurm-apt.log" >&2
    die "apt-get install slurm-wlm munge failed"
  fi
  rm -f "${TMPDIR:-/tmp}/tfstl-slurm-apt.log"
  have_programs || die "slurm-wlm and munge installed, but a program is still missing"
}

# Writes slurm.conf (the node as `slurmd -C` reports this host) and cgroup.conf.
write_config() {
  local host node hw
  host=$(hostname -s)
  [ -n "$host" ] || die "hostname -s is empty"
  # `slurmd -C`: "NodeName=h CPUs=2 Boards=1 SocketsPerBoard=1 CoresPerSocket=2
  # ThreadsPerCore=1 RealMemory=23997" then an UpTime line.
  hw=$(slurmd -C 2>/dev/null | sed -n 's/^NodeName=[^ ]* //p' | head -n 1)
  [[ $hw == *CPUs=* && $hw == *RealMemory=* ]] || die "slurmd -C printed no node line"
  local cpus mem
  cpus=$(sed -n 's/.*CPUs=\([0-9]*\).*/\1/p' <<<"$hw")
  mem=$(sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' <<<"$hw")
  # A job that asks for no memory gets its CPUs' share of the node's, so 1-CPU tasks share
  # the node instead of each taking all of it.
  local per_cpu=$((mem / cpus))
  # The node has a fixed name and address, so nothing depends on resolving the host's name.
  node="NodeName=$NODE NodeAddr=127.0.0.1 NodeHostname=$host $hw State=UNKNOWN"
  cat >"$CONF" <<EOF
# Generated by scale/slurm/local-cluster.sh for a single-node cluster on $host.
ClusterName=$CLUSTER
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCK
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/run/slurmctld.pid
SlurmdPidFile=$D/run/slurmd.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
# No systemd, no cgroups: track a job's processes by parentage, bind nothing.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
MailProg=/bin/true
SchedulerType=sched/backfill
SchedulerParameters=bf_interval=1,sched_min_interval=100000
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=$per_cpu
ReturnToService=2
# Finished jobs stay visible to squeue/scontrol this long (there is no accounting database).
MinJobAge=600
SlurmdTimeout=60
InactiveLimit=0
KillWait=5
$node
PartitionName=$PARTITION Nodes=$NODE Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
  # slurmd loads a cgroup plugin whatever the other plugins are, and cannot start when that
  # fails. cgroup/v1's initialisation touches no file system (and no plugin configured above
  # creates cgroups), whereas autodetect picks cgroup/v2 on a v2-only host, and its
  # initialisation wants systemd (dbus) or a writable cgroup tree.
  cat >"$D/etc/cgroup.conf" <<EOF
# Generated by scale/slurm/local-cluster.sh: no plugin in slurm.conf creates cgroups.
CgroupPlugin=cgroup/v1
IgnoreSystemd=yes
ConstrainCores=no
ConstrainRAMSpace=no
ConstrainDevices=no
EOF
}

start_munge() {
  if command -v mungekey >/dev/null 2>&1; then
    mungekey --create --keyfile="$D/munge/munge.key" --force >/dev/null
  else
    dd if=/dev/urandom of="$D/munge/munge.key" bs=1024 count=1 status=none
  fi
  chmod 400 "$D/munge/munge.key"
  env TFSTL_SLURM_DAEMON="$D" munged \
    --key-file="$D/munge/munge.key" --socket="$SOCK" \
    --pid-file="$D/run/munged.pid" --log-file="$D/log/munged.log" \
    --seed-file="$D/munge/munged.seed" 2>>"$D/log/munged.log" \
    || {
      show_logs
      die "munged did not start"
    }
  wait_for "$WAIT" bash -c "munge -n -S '$SOCK' | unmunge -S '$SOCK'" || {
    show_logs
    die "munge does not answer on $SOCK"
  }
}

node_state() {
  sinfo -h -N -n "$NODE" -o '%T' 2>/dev/null | head -n 1
}

node_idle() {
  case "$(node_state)" in idle | mixed | allocated) return 0 ;; *) return 1 ;; esac
}

is_up() {
  pid_of "$D/run/munged.pid" >/dev/null && pid_of "$D/run/slurmctld.pid" >/dev/null \
    && pid_of "$D/run/slurmd.pid" >/dev/null && [ -s "$CONF" ] && scontrol ping >/dev/null 2>&1 \
    && node_idle
}

up() {
  [ "$(id -u)" = 0 ] || die "must run as root (slurmd starts jobs as their users)"
  install_packages
  if [ -d "$D" ]; then
    if is_up; then
      say "already up: node $NODE $(node_state) (SLURM_CONF=$CONF)"
      return 0
    fi
    say "stale state in $D: stopping what is left of it first"
    down
  fi
  local t0=$SECONDS
  mkdir -p "$D"/{etc,munge,state,spool,run,log}
  chmod 755 "$D" "$D/munge"
  write_config
  start_munge
  env TFSTL_SLURM_DAEMON="$D" slurmctld -f "$CONF" -c 2>>"$D/log/slurmctld.log" || {
    show_logs
    die "slurmctld did not start"
  }
  wait_for "$WAIT" scontrol ping || {
    show_logs
    die "slurmctld does not answer (scontrol ping) after ${WAIT}s"
  }
  env TFSTL_SLURM_DAEMON="$D" slurmd -f "$CONF" -N "$NODE" 2>>"$D/log/slurmd.log" || {
    show_logs
    die "slurmd did not start"
  }
  if ! wait_for "$WAIT" node_idle; then
    scontrol show node "$NODE" >&2 || true
    show_logs
    die "node not idle after ${WAIT}s (state: $(node_state))"
  fi
  say "up in $((SECONDS - t0))s: node $NODE $(node_state), $(sinfo -h -o '%c CPUs, %m MB') (SLURM_CONF=$CONF)"
}

# Sends SIGTERM to the daemons in the pid files given, waits for all, SIGKILL for those left.
stop_daemons() {
  local f p pids=() t=$SECONDS
  for f in "$@"; do
    p=$(pid_of "$f") && pids+=("$p")
  done
  ((${#pids[@]})) || return 0
  kill -TERM "${pids[@]}" 2>/dev/null || true
  for p in "${pids[@]}"; do
    if ! wait_for 20 bash -c "! kill -0 $p"; then
      say "pid $p ($(cat "/proc/$p/comm" 2>/dev/null)) still running after 20s: SIGKILL"
      kill -KILL "$p" 2>/dev/null || true
      wait_for 5 bash -c "! kill -0 $p" || say "pid $p does not die"
    fi
  done
  [ -z "${TFSTL_SLURM_DEBUG:-}" ] || say "daemons stopped in $((SECONDS - t))s"
}

# "pid:start-time" of every process this cluster started: those carrying
# TFSTL_SLURM_DAEMON=$D in their environment (the daemons and slurmstepd, which inherit it from
# slurmd) and all their descendants (the jobs, whose environment is their submitter's). The
# start time tells a pid reused since from the process it named.
cluster_processes() {
  local stat p pp rest
  declare -A parent=() start=()
  for stat in /proc/[0-9]*/stat; do
    { read -r rest <"$stat"; } 2>/dev/null || continue
    p=${stat#/proc/}
    p=${p%/stat}
    # Fields after the ")" closing the command name: state ppid ... starttime (22nd field).
    rest=${rest##*) }
    read -r _ pp _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ st _ <<<"$rest"
    parent[$p]=$pp
    start[$p]=$st
  done
  local -a todo=()
  for p in "${!parent[@]}"; do
    [ "$p" = "$$" ] && continue
    grep -qzxF "TFSTL_SLURM_DAEMON=$D" "/proc/$p/environ" 2>/dev/null && todo+=("$p")
  done
  declare -A seen=()
  while ((${#todo[@]})); do
    p=${todo[-1]}
    unset 'todo[-1]'
    [ -n "${seen[$p]:-}" ] && continue
    seen[$p]=1
    echo "$p:${start[$p]}"
    for pp in "${!parent[@]}"; do
      [ "${parent[$pp]}" = "$p" ] && todo+=("$pp")
    done
  done
  return 0
}

# The pids of "pid:start-time" entries whose process is still that process.
still_alive() {
  local e p st rest
  for e in "$@"; do
    p=${e%%:*}
    { read -r rest <"/proc/$p/stat"; } 2>/dev/null || continue
    rest=${rest##*) }
    read -r _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ _ st _ <<<"$rest"
    [ "$st" = "${e#*:}" ] && echo "$p"
  done
  return 0
}

down() {
  [ -d "$D" ] || {
    say "nothing to stop ($D does not exist)"
    return 0
  }
  local t0=$SECONDS
  if pid_of "$D/run/slurmctld.pid" >/dev/null && scontrol ping >/dev/null 2>&1; then
    local jobs
    jobs=$(squeue -h -o '%A' 2>/dev/null || true)
    if [ -n "$jobs" ]; then
      say "cancelling $(wc -w <<<"$jobs") job(s)"
      # shellcheck disable=SC2086
      scancel $jobs 2>/dev/null || true
      # shellcheck disable=SC2016
      wait_for 30 bash -c '[ -z "$(squeue -h -t R,CG,PD,S -o %A 2>/dev/null)" ]' \
        || say "jobs still listed after 30s"
    fi
  fi
  # Taken before the daemons stop: once slurmstepd is gone its job's processes belong to init.
  local procs left
  mapfile -t procs < <(cluster_processes)
  stop_daemons "$D/run/slurmd.pid" "$D/run/slurmctld.pid" "$D/run/munged.pid"
  left=$(still_alive "${procs[@]}")
  if [ -n "$left" ]; then
    say "stopping leftover processes: $(tr '\n' ' ' <<<"$left")"
    # shellcheck disable=SC2086
    kill -TERM $left 2>/dev/null || true
    # shellcheck disable=SC2016,SC2086
    wait_for 5 bash -c 'for p; do kill -0 "$p" 2>/dev/null && exit 1; done; exit 0' _ $left || true
    left=$(still_alive "${procs[@]}")
    # shellcheck disable=SC2086
    [ -z "$left" ] || kill -KILL $left 2>/dev/null || true
  fi
  rm -rf "$D"
  say "down in $((SECONDS - t0))s ($D removed)"
}

status() {
  if [ ! -d "$D" ]; then
    say "down ($D does not exist)"
    return 1
  fi
  local n p
  for n in munged slurmctld slurmd; do
    if p=$(pid_of "$D/run/$n.pid"); then say "$n: running, pid $p"; else say "$n: not running"; fi
  done
  if scontrol ping >/dev/null 2>&1; then
    sinfo
    squeue
  fi
  is_up
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  status) status ;;
  env) printf 'export SLURM_CONF=%q\n' "$CONF" ;;
  *)
    echo "usage: $0 up|down|status|env" >&2
    exit 2
    ;;
esac
