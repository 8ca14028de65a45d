#!/usr/bin/env bash
# Behaviour-identity check of a refactor: the same smoke runs with two checkouts' crl_bench, then a
# byte comparison of what they write. Runs: crl pretraining inline and with the representation lane
# threaded; `crl-bench run` with one PointNav RL cell; `crl-bench run` with one InstructionNav BC
# cell. Compared: every metrics.csv (timing columns dropped: frames/s and *_s), every
# .safetensors (tensors and metadata as data: JSON key order aside, a walk's cache key aside), every
# episodes.jsonl, results.json (timings dropped).
# Usage: bash scripts/same_behaviour.sh OLD_CHECKOUT NEW_CHECKOUT OUT
set -euo pipefail
OLD=$(realpath "$1"); NEW=$(realpath "$2"); OUT=$3
mkdir -p "$OUT"; OUT=$(realpath "$OUT")
for side in old new; do
  code=$OLD; [ "$side" = new ] && code=$NEW
  o="$OUT/$side"; rm -rf "$o"; mkdir -p "$o"
  cli() { (cd "$code" && OMP_NUM_THREADS=1 PYTHONPATH="$code" python -m crl_bench.cli "$@"); }
  cli pretrain --profile smoke --method crl --seed 0 --out "$o/pre_inline" --overlap-representation False > "$o/log.txt" 2>&1
  cli pretrain --profile smoke --method crl --seed 0 --out "$o/pre_threaded" --overlap-representation True >> "$o/log.txt" 2>&1
  cli run --profile smoke --method crl --task pointnav --seeds 1 --out "$o/run" >> "$o/log.txt" 2>&1
  cli run --profile smoke --method crl --task instruction --learner bc --seeds 1 --out "$o/il" >> "$o/log.txt" 2>&1
  echo "$side done"
done
python - "$OUT" <<'PY'
import csv, hashlib, json, sys
from pathlib import Path
out = Path(sys.argv[1])
def timing(k): return k in ("fps", "frames_per_s") or k.endswith("_s") or "seconds" in k or "wall" in k
def digest(p):
    if p.name == "metrics.csv":
        rows = list(csv.DictReader(open(p)))
        return hashlib.sha256(json.dumps([{k: v for k, v in r.items() if not timing(k)} for r in rows]).encode()).hexdigest()
    if p.name == "results.json":
        def strip(x):
            if isinstance(x, dict): return {k: strip(v) for k, v in x.items() if not timing(k)}
            if isinstance(x, list): return [strip(v) for v in x]
            return x
        return hashlib.sha256(json.dumps(strip(json.loads(p.read_text())), sort_keys=True).encode()).hexdigest()
    if p.suffix == ".safetensors":  # tensors, and metadata as data (a config's key order or a walk's cache key aside)
        from safetensors import safe_open
        h = hashlib.sha256()
        with safe_open(str(p), "np") as f:
            for k in sorted(f.keys()):
                h.update(k.encode() + f.get_tensor(k).tobytes())
            meta = dict(f.metadata() or {})
        if "il_walks" in p.parts:
            meta.pop("key_digest", None)  # the cache key hashes the source
        def parse(v):
            try:
                return json.loads(v)
            except ValueError:
                return v
        h.update(json.dumps({k: parse(v) for k, v in meta.items()}, sort_keys=True).encode())
        return h.hexdigest()
    return hashlib.sha256(p.read_bytes()).hexdigest()
def key(root, p):  # a walk's cache directory is named by the source's hash: compare walks by episode
    rel = p.relative_to(root)
    return str(Path(*rel.parts[:2], "<cache>", *rel.parts[3:])) if "il_walks" in rel.parts else str(rel)
names = ("metrics.csv", "results.json", "episodes.jsonl")
def files(side):
    root = out / side
    return {key(root, p): p for p in root.rglob("*") if p.is_file() and (p.name in names or p.suffix == ".safetensors")}
old, new = files("old"), files("new")
same = [k for k in sorted(old) if k in new and digest(old[k]) == digest(new[k])]
differ = [k for k in sorted(old) if k in new and k not in same]
missing = sorted(set(old) ^ set(new))
for k in same: print("same   ", k)
for k in differ: print("DIFFERS", k)
for k in missing: print("MISSING", k)
print(f"{len(same)} identical, {len(differ)} differ, {len(missing)} on one side only")
sys.exit(1 if differ or missing or not same else 0)
PY
