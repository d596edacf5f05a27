#!/usr/bin/env bash
# GPU check (issue 15, item 6): the engine's speed on one NVIDIA GPU, in at most ~9 minutes.
#
#   1. says which devices JAX sees (and stops, exit 3, if it sees no GPU);
#   2. times the settled-bed benchmark (benchmarks/dem_throughput.py: 10,000 spheres settled
#      20,000 steps, Hertz-Mindlin + rolling friction, 5,000 timed steps in float32 and in
#      float64), time limit 3 min;
#   3. runs one paper-scale excavation (entry 25 deg, 1524 kg/m^3, Earth) with what time is
#      left; a run cut off by the limit checkpoints, and running this script again with the
#      same OUT resumes it where it stopped;
#   4. prints particle-steps/s and wall times, and writes them to $OUT/gpu_check.json.
#
# Needs: run from the repository root, with a Python that has this project's dependencies
# and JAX's CUDA build (pip install -U "jax[cuda12]"; the machine needs no other network).
#
#   OUT=./gpu_out bash benchmarks/gpu_check.sh
#
# Environment: OUT (output folder, default ./gpu_out); PYTHON (default python);
# GPU_CHECK_TOTAL_S (whole budget, default 540 s); BENCH_TIMEOUT_S (benchmark, default 180 s);
# DRY_RUN=1 (detect the devices and print the commands, run nothing else);
# GPU_CHECK_ALLOW_CPU=1 (go on without a GPU: only to test this script).
set -u -o pipefail

OUT="${OUT:-./gpu_out}"
PY="${PYTHON:-python}"
TOTAL_S="${GPU_CHECK_TOTAL_S:-540}"
BENCH_TIMEOUT_S="${BENCH_TIMEOUT_S:-180}"
DRY_RUN="${DRY_RUN:-0}"
EXC_OUT="$OUT/excavate_paper_25deg"
mkdir -p "$OUT"
export PYTHONPATH="src${PYTHONPATH:+:$PYTHONPATH}"
T0=$(date +%s)

log() { echo "[gpu_check +$(( $(date +%s) - T0 )) s] $*" | tee -a "$OUT/gpu_check.log"; }
run() {  # run CMD... (printed; not run under DRY_RUN=1); returns its exit status
    log "\$ $*"
    if [ "$DRY_RUN" = "1" ]; then return 0; fi
    "$@"
}

if [ ! -f benchmarks/dem_throughput.py ]; then
    echo "gpu_check: run me from the repository root (benchmarks/dem_throughput.py not found)" >&2
    exit 2
fi

# ---- 1. devices ------------------------------------------------------------------------------
log "host $(hostname), OUT=$OUT, budget ${TOTAL_S} s"
if command -v nvidia-smi > /dev/null 2>&1; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader \
        2>&1 | tee "$OUT/nvidia-smi.txt" | sed 's/^/  nvidia-smi: /'
else
    log "nvidia-smi not found"
fi
rm -f "$OUT/devices.json"
timeout 120 "$PY" - "$OUT/devices.json" <<'EOF'
import json, sys
try:
    import jax
    devs = jax.devices()
    info = {"jax": jax.__version__, "backend": jax.default_backend(),
            "devices": [f"{d.platform}:{getattr(d, 'device_kind', '')}" for d in devs],
            "gpu": any(d.platform == "gpu" for d in devs)}
except Exception as exc:  # no jax, or its CUDA plugin failed to start
    info = {"error": f"{type(exc).__name__}: {exc}", "gpu": False}
open(sys.argv[1], "w").write(json.dumps(info, indent=2))
print(json.dumps(info))
EOF
[ -s "$OUT/devices.json" ] || echo '{"error": "JAX did not start within 120 s", "gpu": false}' \
    > "$OUT/devices.json"
seen=$("$PY" -c "import json,sys; d=json.load(open(sys.argv[1])); print(d.get('error') or ', '.join(d['devices']))" "$OUT/devices.json" 2>&1)
if ! "$PY" -c "import json,sys; sys.exit(0 if json.load(open(sys.argv[1]))['gpu'] else 1)" "$OUT/devices.json"; then
    log "NO GPU: jax.devices() shows no GPU (it shows: $seen; python: $PY)."
    log "  Install JAX's CUDA build (pip install -U \"jax[cuda12]\") on a machine with an NVIDIA"
    log "  GPU and its driver, then rerun."
    if [ "${GPU_CHECK_ALLOW_CPU:-0}" != "1" ]; then
        log "Nothing was timed (GPU_CHECK_ALLOW_CPU=1 goes on without a GPU, to test this script)."
        exit 3
    fi
    log "GPU_CHECK_ALLOW_CPU=1: going on without a GPU"
else
    log "GPU found: $seen"
fi

# ---- 2. settled-bed throughput -------------------------------------------------------------
log "dem_throughput.py (10,000 spheres; limit ${BENCH_TIMEOUT_S} s)"
b0=$(date +%s)
run timeout -s TERM -k 20 "$BENCH_TIMEOUT_S" "$PY" benchmarks/dem_throughput.py \
    --n 10000 --settle-steps 20000 --relax-steps 1000 --timed-steps 5000 \
    --variants scene --skip-reverse --bed-cache "$OUT/bed10k.pkl" \
    --json "$OUT/dem_throughput.json" 2>&1 | tee "$OUT/dem_throughput.log"
bench_rc=${PIPESTATUS[0]}
bench_s=$(( $(date +%s) - b0 ))
log "dem_throughput.py: exit $bench_rc after $bench_s s (124: cut off by the limit)"

# ---- 3. paper-scale excavation ---------------------------------------------------------------
left=$(( TOTAL_S - ($(date +%s) - T0) - 45 ))  # room for the kill (30 s) and the report
exc_rc=0
exc_s=0
if [ "$left" -lt 60 ]; then
    log "no time left for the excavation ($left s)"
    exc_rc=-1
else
    log "paper-scale excavation, entry 25 deg, Earth (limit $left s; rerun to resume)"
    e0=$(date +%s)
    run timeout -s TERM -k 30 "$left" "$PY" -m jaxregolith.cli dem excavate \
        --entry-angle 25 --bulk-density 1524 --gravity earth --scale paper \
        --out "$EXC_OUT" --no-progress 2>&1 | tee -a "$OUT/excavate.log"
    exc_rc=${PIPESTATUS[0]}
    exc_s=$(( $(date +%s) - e0 ))
    log "excavation: exit $exc_rc after $exc_s s (124: cut off by the limit, checkpointed)"
fi

# ---- 4. report -------------------------------------------------------------------------------
[ "$DRY_RUN" = "1" ] && { log "dry run: nothing timed"; exit 0; }
"$PY" - "$OUT" "$EXC_OUT" "$bench_rc" "$bench_s" "$exc_rc" "$exc_s" "$(( $(date +%s) - T0 ))" <<'EOF'
import glob, json, os, pickle, sys
out, exc, bench_rc, bench_s, exc_rc, exc_s, total = sys.argv[1:]
rep = {"devices": json.load(open(os.path.join(out, "devices.json"))),
       "dem_throughput": {"exit": int(bench_rc), "wall_s": float(bench_s)},
       "excavation": {"exit": int(exc_rc), "wall_s": float(exc_s), "out": exc},
       "total_wall_s": float(total)}
path = os.path.join(out, "dem_throughput.json")
if os.path.isfile(path):
    d = json.load(open(path))
    rep["dem_throughput"]["rows"] = [
        {k: r[k] for k in ("dtype", "variant", "particle_steps_per_s", "seconds", "pairs")}
        for r in d["forward"]]
else:  # cut off: the rows it printed
    rows = []
    for line in open(os.path.join(out, "dem_throughput.log"), errors="replace"):
        f = line.split()
        if len(f) >= 7 and f[0] in ("float32", "float64"):
            rows.append({"dtype": f[0], "variant": f"{f[1]}/{f[2]}",
                         "particle_steps_per_s": float(f[4]), "seconds": float(f[5]),
                         "pairs": int(f[6])})
    rep["dem_throughput"]["rows"] = rows
summ = os.path.join(exc, "summary.json")
if os.path.isfile(summ):
    s = json.load(open(summ))
    rep["excavation"].update(finished=True, steps=s.get("steps"),
                             simulated_particles=s.get("simulated_particles"),
                             stepping_wall_s=s.get("wall_s"), total_wall_s=s.get("total_wall_s"),
                             peak_torque_Nm=s.get("peak_torque_Nm"))
    if s.get("wall_s"):
        rep["excavation"]["particle_steps_per_s"] = (s["simulated_particles"] * s["steps"]
                                                     / s["wall_s"])
else:
    rep["excavation"]["finished"] = False
    rep["excavation"]["bed_poured"] = bool(glob.glob(os.path.join(exc, "checkpoint", "bed-*.npz")))
    ckpts = glob.glob(os.path.join(exc, "checkpoint", "sweep-*.ckpt"))
    if ckpts:
        from jaxregolith.dem.driver import state_from_arrays
        blob = pickle.load(open(ckpts[0], "rb"))
        st = state_from_arrays(blob["state"])
        n, steps = st.particles.n, int(st.step)
        rep["excavation"].update(samples_done=len(blob["torque"]), steps_done=steps,
                                 simulated_particles=n, stepping_wall_s=blob["wall_s"])
        if blob["wall_s"]:
            rep["excavation"]["particle_steps_per_s"] = n * steps / blob["wall_s"]
json.dump(rep, open(os.path.join(out, "gpu_check.json"), "w"), indent=2)
print("\n=== gpu_check summary ===")
print("devices:", ", ".join(rep["devices"].get("devices", [])))
b = rep["dem_throughput"]
print(f"settled bed, 10,000 spheres: exit {b['exit']}, {b['wall_s']:.0f} s")
for r in b.get("rows", []):
    print(f"  {r['dtype']:<8} {r['variant']:<7} {r['particle_steps_per_s']:.3e} particle-steps/s"
          f" ({r['seconds']:.1f} s for the timed steps)")
e = rep["excavation"]
state = ("finished" if e.get("finished") else
         f"not finished ({e.get('samples_done', 0)} samples done; bed poured: "
         f"{e.get('bed_poured', '?')}; rerun to resume)")
print(f"paper excavation 25 deg: exit {e['exit']}, {e['wall_s']:.0f} s, {state}")
if "particle_steps_per_s" in e:
    print(f"  {e['simulated_particles']} particles x {e.get('steps') or e.get('steps_done')} steps:"
          f" {e['particle_steps_per_s']:.3e} particle-steps/s while stepping")
print(f"total {rep['total_wall_s']:.0f} s; everything is in {out}")
EOF
