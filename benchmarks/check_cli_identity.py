"""Record, then compare, every ``--json`` output of the CLI on the bench data (issue 22's check).

``record DIR`` runs the commands below and writes one JSON file per command; ``compare DIR`` runs
them again and reports every command whose output differs (keys ending in ``seconds`` are
dropped: they time the machine, not the code). Run ``record`` before a refactor and ``compare``
after it:

    python benchmarks/check_cli_identity.py record /tmp/cli-before
    python benchmarks/check_cli_identity.py compare /tmp/cli-before

The bench data are the real laser-tracker session in ../shared/data and a simulated cable session
(paper preset, seed 3) written into DIR.
"""
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from calib_core.methods import algorithm_keys

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "irb120-lasertracker"


def commands(work: Path) -> dict[str, list[str]]:
    """Name -> argv (after ``armcal``) of every command checked; files are written under ``work``."""
    sim = work / "sim"
    cable = str(sim / "paper-seed3.csv")
    out = {"simulate": ["simulate", "--preset", "paper", "--seed", "3", "--out", str(sim)]}
    for key in algorithm_keys():
        out[f"calibrate-real-{key}"] = ["calibrate", str(REAL), "--robot", "irb120_mdh", "--algorithm", key,
                                        "--json", "--quiet", "--save-model", str(work / f"real-{key}.json")]
        out[f"calibrate-cable-{key}"] = ["calibrate", cable, "--algorithm", key, "--json", "--quiet",
                                         "--save-model", str(work / f"cable-{key}.json")]
    out["benchmark"] = ["benchmark", "--preset", "paper", "--methods", "lm,phys,ekf", "--seeds", "2", "--json",
                        "--quiet"]
    out["plan"] = ["plan", "--measurement", "cable", "--anchor", "350,-450,50", "--tool", "0,0,118", "--n", "20",
                   "--json", "--candidates", "300"]
    for key in ("lm", "phys", "em", "rbf"):
        out[f"validate-{key}"] = ["validate", str(work / f"real-{key}.json"), str(REAL), "--smr", "2", "--json"]
        out[f"compensate-{key}"] = ["compensate", str(work / f"real-{key}.json"), str(work / "targets.csv"),
                                    "--json"]
    out["iso9283-plan"] = ["iso9283", "plan", "--robot", "irb120", "--out", str(work / "iso.csv"), "--json"]
    return out


def _targets(work: Path) -> None:
    rows = ["x,y,z"] + [f"{300 + 10 * i},{-100 + 20 * i},{400 - 5 * i}" for i in range(12)]
    (work / "targets.csv").write_text("\n".join(rows) + "\n")


def _stable(value):
    if isinstance(value, dict):
        return {k: _stable(v) for k, v in value.items() if not k.endswith("seconds")}
    if isinstance(value, list):
        return [_stable(v) for v in value]
    return value


def largest_difference(a, b) -> float:
    """Largest |a - b| over the numbers two outputs share (inf where their shapes or texts differ)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return float("inf")
        return max((largest_difference(a[k], b[k]) for k in a), default=0.0)
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return float("inf")
        return max((largest_difference(x, y) for x, y in zip(a, b)), default=0.0)
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool) and not isinstance(b, bool):
        return abs(float(a) - float(b))
    return 0.0 if a == b else float("inf")


def run_all(work: Path) -> dict[str, object]:
    """Run every command; returns name -> parsed JSON (or the error text)."""
    work.mkdir(parents=True, exist_ok=True)
    _targets(work)
    results = {}
    for name, argv in commands(work).items():
        proc = subprocess.run(["armcal", *argv], capture_output=True, text=True)
        text = proc.stdout.strip()
        try:
            results[name] = _stable(json.loads(text)) if text.startswith(("{", "[")) else {"rc": proc.returncode}
        except json.JSONDecodeError:
            results[name] = {"rc": proc.returncode, "stdout": text}
        print(name, proc.returncode, flush=True)
    return results


def main(mode: str, directory: str) -> int:
    ref = Path(directory)
    if mode == "record":
        results = run_all(ref / "work")
        (ref / "outputs.json").write_text(json.dumps(results, indent=1))
        return 0
    before = json.loads((ref / "outputs.json").read_text())
    with tempfile.TemporaryDirectory() as tmp:       # each run its own files; paths as recorded
        work = Path(tmp) / "work"
        after = json.loads(json.dumps(run_all(work)).replace(str(work), str(ref / "work")))
    different = [k for k in before if before[k] != after.get(k)]
    print(f"{len(before) - len(different)} of {len(before)} outputs identical; different: {different or 'none'}")
    for name in different:
        print(f"  {name}: largest difference {largest_difference(before[name], after.get(name)):.3g}")
    return 1 if different else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
