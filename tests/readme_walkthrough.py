"""Run every command of the README, in order, in a fresh clone: the manual as a user meets it.

The suite's ``test_readme.py`` parses every ``vsvio`` line against the CLI and runs the cheap
ones; this script runs them all for real, from ``make demo`` on, in the order the README
gives them, so that each command finds what the commands before it made. It is too slow for
the suite (3¼ hours of command time on a loaded 2-core EPYC): run it by hand,
or with ``make readme-walkthrough``::

    git clone . /tmp/vsvio-clone
    python tests/readme_walkthrough.py --clone /tmp/vsvio-clone --report walkthrough.json

Commands that need what a clone cannot have (a GPU, downloaded datasets or weights) are
listed with the reason and not run; a long-running server (``tensorboard``) runs for a few
seconds. The report holds each command's exit code, seconds and the tail of its output; the
script exits 1 if any command that ran failed.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_readme import shell_commands  # noqa: E402

#: (pattern, why it is not run here). The README says where to get what each one needs.
NEEDS_OUTSIDE = (
    (r"--device cuda|^torchrun ", "needs a CUDA GPU"),
    (r"--data data/kitti\b", "needs KITTI odometry, downloaded (README: Real data and weights)"),
    (r"^vsvio import-original ", "needs the paper's checkpoint, downloaded"),
    (r"^vsvio import-flownet ", "needs FlowNet-S weights, downloaded"),
    (r"^make test$", "the suite itself: CI runs it on a clean clone (.ci/run)"),
)
#: Servers that run until stopped: started, and counted as working if still up after this.
SERVERS = {r"^tensorboard ": 8.0}


def why_skipped(command: str) -> str | None:
    return next((why for pattern, why in NEEDS_OUTSIDE if re.search(pattern, command)), None)


def run(command: str, clone: Path, env: dict) -> dict:
    seconds = next((s for p, s in SERVERS.items() if re.search(p, command)), None)
    t0 = time.perf_counter()
    try:
        done = subprocess.run(["bash", "-c", command], cwd=clone, env=env, capture_output=True,
                              text=True, timeout=seconds)  # fmt: skip
        rc, out = done.returncode, done.stdout + done.stderr
    except subprocess.TimeoutExpired as stopped:
        rc, out = 0, f"(still serving after {seconds:.0f} s: stopped)\n{stopped.stdout or ''}"
    return {"command": command, "rc": rc, "seconds": round(time.perf_counter() - t0, 1),
            "tail": out[-1500:]}  # fmt: skip


def main(clone: Path, report: Path, start: int) -> int:
    env = dict(os.environ)
    env["PATH"] = f"{clone / '.venv' / 'bin'}{os.pathsep}{env['PATH']}"
    env.pop("VIRTUAL_ENV", None)
    results = []
    for i, command in enumerate(shell_commands()):
        if i < start:
            continue
        skipped = why_skipped(command)
        if skipped:
            results.append({"command": command, "skipped": skipped})
            print(f"[{i:2d}] skip  {command[:90]}  ({skipped})", flush=True)
            continue
        result = run(command, clone, env)
        results.append(result)
        mark = "ok  " if result["rc"] == 0 else f"rc {result['rc']}"
        print(f"[{i:2d}] {mark} {result['seconds']:7.1f} s  {command[:90]}", flush=True)
        if result["rc"]:
            print("      " + result["tail"].strip().splitlines()[-1][:200], flush=True)
        report.write_text(json.dumps(results, indent=1))
    failed = [r for r in results if r.get("rc")]
    print(f"{len(results)} commands: {len(failed)} failed, "
          f"{sum('skipped' in r for r in results)} not run here")  # fmt: skip
    return 1 if failed else 0


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clone", type=Path, required=True, help="a fresh clone of vsvio")
    parser.add_argument("--report", type=Path, default=Path("walkthrough.json"))
    parser.add_argument("--start", type=int, default=0, help="skip the first START commands")
    args = parser.parse_args()
    sys.exit(main(args.clone.resolve(), args.report.resolve(), args.start))
