"""Environment speed: a raw SAPIEN render loop vs. a crl-bench env, side by side on the same house.

Measured in one run (see ``benchmarks/README.md`` for what each column means):

1. **raw**: a plain ``sapien.Scene`` (on the env's render device) holding the house
   (:func:`crl_bench.scenes.build.add_house_to_sapien_scene`, built as the env builds it) and one
   camera at the agent's height and field of view; per frame ``update_render`` + ``take_picture`` +
   ``get_picture("Color")`` -> uint8 RGB numpy array. The camera uses the env's shader pack
   (``--shader``) and replays the camera poses of the env's run just before it (the same views);
   in a worker process of its own it follows a random walk over the navigable cells instead.
2. **env**: ``gym.make(task, split=..., house_indices=[index], image_size=S)``, reset once, then
   ``env.step`` with random actions from {MOVE_FORWARD, TURN_LEFT, TURN_RIGHT}; the RGB observation
   is converted to a numpy array every step. ``gym.make`` + the first ``reset`` are also timed in a
   fresh ``python -c`` process (the first render of a process compiles shaders: seconds).
3. env/raw: the fraction of the raw render rate the env keeps.
   **miniworld** (``--measure ... miniworld``): MiniWorld's ``MiniWorld-FourRooms-v0`` at the same
   resolution, headless (``benchmarks/peers.py``), random turn/forward steps, in the same rotation.
4. ``--processes P``: both loops again in P ``forkserver`` worker processes at once (each on its own
   copy); the total rate is the sum of the workers' rates.
5. ``--sweep-threads``: the env loop for torch threads {1, 2} x ``LP_NUM_THREADS`` {unset, 1, 2}, each
   in a fresh process (``LP_NUM_THREADS`` is read by lavapipe when the Vulkan device is created).

Example (the final measurement, on a quiet machine)::

    python benchmarks/env_speed.py --size 64 128 256 --steps 300 --repeats 3 --processes 2 --sweep-threads \\
        --json runs/bench/env_speed.json
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import queue as _queue
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

from crl_bench.registry import task_id, task_names  # noqa: E402  (the live task registry)
from crl_bench.scenes.shading import DEFAULT_SHADER, SHADERS

sys.path.insert(0, str(Path(__file__).resolve().parent))
from loops import AGENT_RADIUS, EnvLoop, RawLoop, random_walk  # noqa: E402, F401  (re-exported for the tests)
from peers import MiniWorldLoop  # noqa: E402

SWEEP_TORCH = (1, 2)
SWEEP_LP = (None, 1, 2)
SCRIPT = Path(__file__).resolve()
REPO = SCRIPT.parent.parent


# ---------------------------------------------------------------------------------------------- machine
def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _mesa_version() -> str:
    from crl_bench.doctor import mesa_version

    return mesa_version()


def machine_info() -> dict:
    """CPU, core count, date, library versions, renderer and thread settings of this process."""
    import mani_skill
    import sapien
    import torch

    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    try:
        device = str(sapien.render.get_device_summary()).strip().splitlines()[0]
    except Exception:  # noqa: BLE001 (older SAPIEN, or no device yet: informational only)
        device = "unknown"
    return {
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "cpu": _cpu_model(),
        "nproc": os.cpu_count(),
        "cpus_usable": affinity,
        "loadavg": [round(x, 2) for x in os.getloadavg()],
        "python": platform.python_version(),
        "platform": platform.platform(),
        "torch": torch.__version__,
        "sapien": sapien.__version__,
        "mani_skill": mani_skill.__version__,
        "mesa_vulkan_drivers": _mesa_version(),
        "render_device": device,
        "torch_threads": torch.get_num_threads(),
        "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS", "unset"),
    }


# ---------------------------------------------------------------------------------------------- measuring
def _rates(n: int, seconds: list[float]) -> dict:
    rates = [n / s for s in seconds]
    return {"fps": statistics.median(rates), "fps_runs": rates, "ms_per_frame": 1000.0 / statistics.median(rates),
            "frames_per_run": n, "runs": len(rates)}


def measure_size(task: str, split: str, index: int, size: int, steps: int, warmup: int, repeats: int = 1,
                 seed: int = 0, which: tuple[str, ...] = ("raw", "env"), shader: str = DEFAULT_SHADER) -> dict:
    """Raw and env loops in this process at one image size; timed runs interleave raw/env per repeat."""
    raw = RawLoop(split, index, size, warmup + steps * repeats, seed, shader) if "raw" in which else None
    env = EnvLoop(task, split, index, size, seed, shader) if "env" in which else None
    mw = MiniWorldLoop(size, seed) if "miniworld" in which else None
    loops = (("env", env), ("raw", raw), ("miniworld", mw))  # the raw loop replays the env's poses

    def run(name, loop, n):
        if name == "raw" and env is not None:
            loop.replay(env.poses)
        return loop.run(n)

    t_warm = {}
    for name, loop in loops:
        if loop is not None:
            t_warm[name] = run(name, loop, warmup)
    times: dict[str, list[float]] = {"raw": [], "env": [], "miniworld": []}
    for _ in range(repeats):
        for name, loop in loops:
            if loop is not None:
                times[name].append(run(name, loop, steps))
    out: dict = {"size": size, "shader": shader}
    if raw is not None:
        out["raw"] = {**_rates(steps, times["raw"]), "setup_s": raw.setup_s, "warmup_s": t_warm["raw"],
                      "shader_pack": raw.shader_pack, "mean_pixel": float(raw.last.mean())}
        raw.close()
    if env is not None:
        out["env"] = {**_rates(steps, times["env"]), "make_s_in_process": env.make_s,
                      "reset_s_in_process": env.reset_s, "warmup_s": t_warm["env"], "rgb_shape": list(env.rgb_shape),
                      "episode_resets": env.resets, "mean_pixel": float(env.last.mean()),
                      "rendered_fraction": env.rendered_fraction}
        env.close()
    if mw is not None:
        out["miniworld"] = {**_rates(steps, times["miniworld"]), "setup_s": mw.setup_s, "warmup_s": t_warm["miniworld"],
                            "rgb_shape": list(mw.rgb_shape), "episode_resets": mw.resets,
                            "mean_pixel": float(mw.last.mean())}
        mw.close()
    if raw is not None and env is not None:
        out["ratio_env_over_raw"] = out["env"]["fps"] / out["raw"]["fps"]
        out["ratio_env_rendered_over_raw"] = out["env"]["fps"] * env.rendered_fraction / out["raw"]["fps"]
        out["env_overhead_ms"] = out["env"]["ms_per_frame"] - out["raw"]["ms_per_frame"]
    if mw is not None and env is not None:
        out["ratio_env_over_miniworld"] = out["env"]["fps"] / out["miniworld"]["fps"]
    return out


_STARTUP_CODE = """
import json, time
t0 = time.perf_counter()
import torch
torch.set_num_threads({threads})
import gymnasium as gym
import crl_bench.tasks  # noqa: F401  (registers the tasks)
t1 = time.perf_counter()
env = gym.make({task_id!r}, split={split!r}, house_indices=[{index}], image_size={size}, shader={shader!r})
t2 = time.perf_counter()
env.reset(seed=0)
t3 = time.perf_counter()
env.step(1)
t4 = time.perf_counter()
env.close()
print("RESULT " + json.dumps(dict(import_s=t1 - t0, make_s=t2 - t1, reset_s=t3 - t2, first_step_s=t4 - t3)))
"""


def measure_startup(task: str, split: str, index: int, size: int, torch_threads: int = 1,
                    extra_env: dict | None = None, timeout: float = 600.0, shader: str = DEFAULT_SHADER) -> dict:
    """``import`` / ``gym.make`` / first ``reset`` / first ``step`` seconds in a fresh ``python -c`` process."""
    code = _STARTUP_CODE.format(threads=torch_threads, task_id=task_id(task), split=split, index=index, size=size,
                               shader=shader)
    env = dict(os.environ, **(extra_env or {}))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=REPO,
                          timeout=timeout)
    wall = time.perf_counter() - t0
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"startup subprocess failed (rc {proc.returncode}):\n{proc.stderr[-3000:]}")
    out = json.loads(lines[-1][len("RESULT "):])
    out["make_plus_reset_s"] = out["make_s"] + out["reset_s"]
    out["process_wall_s"] = wall
    return out


def _worker(kind: str, task: str, split: str, index: int, size: int, steps: int, warmup: int, seed: int,
            torch_threads: int, shader: str, barrier, queue) -> None:
    """One measuring process of :func:`measure_parallel`: set up, warm up, wait for all, time ``steps``."""
    try:
        import torch

        torch.set_num_threads(torch_threads)
        loop = (RawLoop(split, index, size, warmup + steps, seed, shader) if kind == "raw"
                else MiniWorldLoop(size, seed) if kind == "miniworld"
                else EnvLoop(task, split, index, size, seed, shader))
        loop.run(warmup)
        barrier.wait(timeout=900)
        start = time.monotonic()
        seconds = loop.run(steps)
        end = time.monotonic()
        loop.close()
        queue.put({"seed": seed, "fps": steps / seconds, "seconds": seconds, "start": start, "end": end})
    except BaseException:  # noqa: BLE001 (reported to the parent, which raises)
        queue.put({"seed": seed, "error": traceback.format_exc()})
        barrier.abort()


def measure_parallel(kind: str, processes: int, task: str, split: str, index: int, size: int, steps: int,
                     warmup: int, seed: int = 0, torch_threads: int = 1, shader: str = DEFAULT_SHADER) -> dict:
    """``kind`` ('raw', 'env' or 'miniworld') loops in ``processes`` forkserver workers timed over the same window."""
    import multiprocessing as mp

    ctx = mp.get_context("forkserver")
    barrier, queue = ctx.Barrier(processes), ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(kind, task, split, index, size, steps, warmup, seed + 1 + k,
                                               torch_threads, shader, barrier, queue)) for k in range(processes)]
    for p in procs:
        p.start()
    results: list[dict] = []
    while len(results) < processes:
        try:
            results.append(queue.get(timeout=5))
        except _queue.Empty:  # check that no worker died without reporting
            dead = [p.exitcode for p in procs if p.exitcode not in (None, 0)]
            if dead:
                for p in procs:
                    if p.is_alive():
                        p.terminate()
                raise RuntimeError(f"a {kind} worker died (exit codes {dead})") from None
    for p in procs:
        p.join(timeout=60)
    errors = [r["error"] for r in results if "error" in r]
    if errors:
        raise RuntimeError(f"a {kind} worker failed:\n{errors[0]}")
    window = max(r["end"] for r in results) - min(r["start"] for r in results)
    return {"processes": processes, "total_fps": sum(r["fps"] for r in results),
            "per_process_fps": [r["fps"] for r in results], "window_fps": processes * steps / window}


def measure_sweep(task: str, split: str, index: int, sizes: list[int], steps: int, warmup: int, repeats: int,
                  torch_values=SWEEP_TORCH, lp_values=SWEEP_LP) -> list[dict]:
    """The single-process env loop per (torch threads, LP_NUM_THREADS), each in a fresh process."""
    rows = []
    for lp in lp_values:
        for threads in torch_values:
            env = dict(os.environ)
            env.pop("LP_NUM_THREADS", None)
            if lp is not None:
                env["LP_NUM_THREADS"] = str(lp)
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "sweep.json"
                cmd = [sys.executable, str(SCRIPT), "--measure", "env", "--task", task, "--split", split,
                       "--index", str(index), "--size", *map(str, sizes), "--steps", str(steps), "--warmup",
                       str(warmup), "--repeats", str(repeats), "--torch-threads", str(threads), "--quiet",
                       "--json", str(path)]
                proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)
                if proc.returncode != 0:
                    raise RuntimeError(f"sweep run failed: {' '.join(cmd)}\n{proc.stderr[-3000:]}")
                res = json.loads(path.read_text())
            rows.append({"torch_threads": threads, "LP_NUM_THREADS": "unset" if lp is None else lp,
                         "env_fps": {str(r["size"]): r["env"]["fps"] for r in res["results"]}})
    return rows


# ---------------------------------------------------------------------------------------------- report
def _f(x: float | None, nd: int = 1) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


def format_report(data: dict) -> str:
    """The Markdown report of a result dict (as written by ``--json``)."""
    m, c = data["machine"], data["config"]
    lines = [f"# env speed: {task_id(c['task'])} vs raw SAPIEN, house {c['split']}/{c['index']:04d}", ""]
    lines += [f"- date: {m['date']}",
              f"- cpu: {m['cpu']} (nproc {m['nproc']}, usable {m['cpus_usable']}; loadavg at start "
              f"{' '.join(map(str, m['loadavg']))})",
              f"- renderer: {m['render_device']}; mesa-vulkan-drivers {m['mesa_vulkan_drivers']}",
              f"- sapien {m['sapien']}, mani_skill {m['mani_skill']}, torch {m['torch']}, python {m['python']}",
              f"- torch threads {m['torch_threads']}, LP_NUM_THREADS {m['LP_NUM_THREADS']}; "
              f"{c['steps']} timed steps x {c['repeats']} run(s) after {c['warmup']} warm-up steps", ""]
    res = data["results"]
    # MiniWorld runs once per size (with the first shader): every row of that size compares with it
    mw_of = {r["size"]: r["miniworld"] for r in res if "miniworld" in r}
    pmw_of = {r["size"]: r["parallel"]["miniworld"] for r in res if "miniworld" in r.get("parallel", {})}

    def over(a: dict | None, b: dict | None, key: str = "fps") -> float | None:
        return a[key] / b[key] if a and b else None

    if any("raw" in r or "env" in r or "miniworld" in r for r in res):
        lines += ["| size | shader | raw SAPIEN frames/s | env steps/s | env/raw | env renders/step "
                  "| env rendered/raw | MiniWorld steps/s | env/MiniWorld | raw ms/frame | env ms/step "
                  "| env overhead ms/step |",
                  "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in res:
            raw, env, mw = r.get("raw"), r.get("env"), mw_of.get(r["size"])
            lines.append(f"| {r['size']} | {r.get('shader', '-')} | {_f(raw and raw['fps'])} | "
                         f"{_f(env and env['fps'])} | "
                         f"{_f(r.get('ratio_env_over_raw'), 2)} | {_f(env and env.get('rendered_fraction'), 2)} | "
                         f"{_f(r.get('ratio_env_rendered_over_raw'), 2)} | {_f(mw and mw['fps'])} | "
                         f"{_f(over(env, mw), 2)} | {_f(raw and raw['ms_per_frame'], 2)} | "
                         f"{_f(env and env['ms_per_frame'], 2)} | {_f(r.get('env_overhead_ms'), 2)} |")
        lines.append("")
    if any("startup" in r for r in res):
        lines += ["Fresh process (`python -c`):", "",
                  "| size | shader | import s | gym.make s | first reset s | make + reset s | first step s "
                  "| process wall s |",
                  "|---:|---|---:|---:|---:|---:|---:|---:|"]
        for r in res:
            s = r.get("startup")
            if s:
                lines.append(f"| {r['size']} | {r.get('shader', '-')} | {_f(s['import_s'], 2)} | "
                             f"{_f(s['make_s'], 2)} | {_f(s['reset_s'], 2)} | "
                             f"{_f(s['make_plus_reset_s'], 2)} | {_f(s['first_step_s'], 3)} | "
                             f"{_f(s['process_wall_s'], 2)} |")
        lines.append("")
    if any("parallel" in r for r in res):
        p = next(r["parallel"] for r in res if "parallel" in r)
        n = next(iter(p.values()))["processes"]
        lines += [f"{n} worker processes (forkserver), total = sum of the workers' rates:", "",
                  f"| size | shader | raw frames/s, {n} procs | raw scaling | env steps/s, {n} procs | env scaling "
                  f"| env/raw | "
                  f"MiniWorld steps/s, {n} procs | env/MiniWorld |",
                  "|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
        for r in res:
            p = r.get("parallel")
            if not p:
                continue
            praw, penv = p.get("raw"), p.get("env")
            sraw = praw and "raw" in r and praw["total_fps"] / r["raw"]["fps"]
            senv = penv and "env" in r and penv["total_fps"] / r["env"]["fps"]
            ratio = praw and penv and penv["total_fps"] / praw["total_fps"]
            pmw = pmw_of.get(r["size"])
            rmw = over(penv, pmw, "total_fps")
            lines.append(f"| {r['size']} | {r.get('shader', '-')} | {_f(praw and praw['total_fps'])} | "
                         f"{_f(sraw or None, 2)}x | "
                         f"{_f(penv and penv['total_fps'])} | {_f(senv or None, 2)}x | {_f(ratio or None, 2)} | "
                         f"{_f(pmw and pmw['total_fps'])} | {_f(rmw or None, 2)} |")
        lines.append("")
    if data.get("sweep"):
        sizes = list(data["sweep"][0]["env_fps"])
        lines += ["Env steps/s by thread settings (single process, each row a fresh process):", "",
                  "| torch threads | LP_NUM_THREADS | " + " | ".join(f"{s} px" for s in sizes) + " |",
                  "|---:|---:|" + "---:|" * len(sizes)]
        for row in data["sweep"]:
            lines.append(f"| {row['torch_threads']} | {row['LP_NUM_THREADS']} | "
                         + " | ".join(_f(row["env_fps"][s]) for s in sizes) + " |")
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, nargs="+", default=[64, 128, 256], help="square image sizes (pixels)")
    p.add_argument("--steps", type=int, default=300, help="timed frames/steps per loop and run")
    p.add_argument("--warmup", type=int, default=20, help="untimed frames/steps before timing")
    p.add_argument("--repeats", type=int, default=1, help="timed runs per loop (raw/env interleaved); median")
    p.add_argument("--split", default="val")
    p.add_argument("--index", type=int, default=3, help="house index within the split")
    p.add_argument("--task", choices=task_names(), default="explore")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--processes", type=int, default=1, help="also measure with this many worker processes (>1)")
    p.add_argument("--torch-threads", type=int, default=1, help="torch.set_num_threads in the measuring processes")
    p.add_argument("--lp-threads", type=int, default=None,
                   help="set LP_NUM_THREADS (lavapipe threads) at process start (re-executes the script)")
    p.add_argument("--sweep-threads", action="store_true",
                   help="also run the env loop for torch threads {1,2} x LP_NUM_THREADS {unset,1,2}")
    p.add_argument("--sweep-only", action="store_true", help="only the thread sweep")
    p.add_argument("--sweep-torch", type=int, nargs="+", default=list(SWEEP_TORCH), help="torch threads to sweep")
    p.add_argument("--sweep-lp", nargs="+", default=["unset" if v is None else str(v) for v in SWEEP_LP],
                   help="LP_NUM_THREADS values to sweep ('unset': lavapipe's default; 0: render on the calling thread)")
    p.add_argument("--measure", nargs="+", choices=("raw", "env", "miniworld", "startup"),
                   default=["raw", "env", "startup"],
                   help="which measurements to run (miniworld: MiniWorld-FourRooms-v0 at the same size)")
    p.add_argument("--shader", nargs="+", choices=SHADERS, default=[DEFAULT_SHADER],
                   help="camera shader pack(s) of both loops; several: each measured in turn, per size")
    p.add_argument("--json", type=Path, default=None, help="write the results here")
    p.add_argument("--quiet", action="store_true", help="do not print the report")
    return p


def run_benchmark(args: argparse.Namespace) -> dict:
    """All measurements the arguments ask for, as one JSON-able dict."""
    import torch

    torch.set_num_threads(args.torch_threads)
    machine = machine_info()
    config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    results = []
    if not args.sweep_only:
        for size in args.size:
            for k, shader in enumerate(args.shader):  # MiniWorld does not depend on our shader: once per size
                kinds = [w for w in ("raw", "env", "miniworld") if w in args.measure and (w != "miniworld" or k == 0)]
                r = (measure_size(args.task, args.split, args.index, size, args.steps, args.warmup, args.repeats,
                                  args.seed, tuple(kinds), shader) if kinds else {"size": size, "shader": shader})
                if "startup" in args.measure:
                    r["startup"] = measure_startup(args.task, args.split, args.index, size, args.torch_threads,
                                                   shader=shader)
                if args.processes > 1:
                    r["parallel"] = {kind: measure_parallel(kind, args.processes, args.task, args.split, args.index,
                                                            size, args.steps, args.warmup, args.seed,
                                                            args.torch_threads, shader)
                                     for kind in (kinds or ["raw", "env"])}
                results.append(r)
    data = {"machine": machine, "config": config, "results": results}
    if args.sweep_threads or args.sweep_only:
        lp = [None if v == "unset" else int(v) for v in args.sweep_lp]
        data["sweep"] = measure_sweep(args.task, args.split, args.index, args.size, args.steps, args.warmup,
                                      args.repeats, args.sweep_torch, lp)
    data["machine"]["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    return data


def _check_finite(data: dict) -> None:
    for r in data["results"]:
        for k in ("raw", "env", "miniworld"):
            if k in r and not (math.isfinite(r[k]["fps"]) and r[k]["fps"] > 0):
                raise RuntimeError(f"bad {k} rate at size {r['size']}: {r[k]['fps']}")


def main(argv: list[str] | None = None, allow_reexec: bool = True) -> dict:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.lp_threads is not None and os.environ.get("LP_NUM_THREADS") != str(args.lp_threads):
        # lavapipe reads LP_NUM_THREADS when the Vulkan device is created: start afresh with it set
        if not allow_reexec or "sapien" in sys.modules:
            raise SystemExit("--lp-threads must be applied at process start: set LP_NUM_THREADS in the environment")
        sys.stdout.flush()
        sys.stderr.flush()
        os.execve(sys.executable, [sys.executable, str(SCRIPT), *argv],
                  dict(os.environ, LP_NUM_THREADS=str(args.lp_threads)))
    for name in ("size", "steps"):
        if any(v < 1 for v in (getattr(args, name) if name == "size" else [args.steps])):
            raise SystemExit(f"--{name} must be positive")
    data = run_benchmark(args)
    _check_finite(data)
    if not args.quiet:
        print(format_report(data))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(data, indent=2) + "\n")
        if not args.quiet:
            print(f"wrote {args.json}")
    return data


if __name__ == "__main__":
    main()
