"""The score of the last `make mutation` run: killed / (all - equivalent), and the survivors.

Equivalent mutants (no test can tell them from the original) are listed with the reason in
``bench/mutation_equivalent.txt`` (one ``mutant-name  reason`` per line) and left out of the
score. Target: at least 85 % of the non-equivalent mutants of the core killed.
"""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    out = subprocess.run(
        [str(Path(sys.executable).parent / "mutmut"), "results", "--all", "true"],
        capture_output=True,
        text=True,
    ).stdout
    status = {}
    for line in out.splitlines():
        name, sep, state = line.strip().rpartition(": ")
        if sep:
            status[name] = state
    equivalent = {}
    eq_file = HERE / "mutation_equivalent.txt"
    if eq_file.exists():
        for line in eq_file.read_text().splitlines():
            if line.strip() and not line.startswith("#"):
                name, _, why = line.strip().partition(" ")
                equivalent[name] = why.strip()
    counts = Counter(status.values())
    survivors = [n for n, s in status.items() if s != "killed" and n not in equivalent]
    considered = len(status) - len([n for n in equivalent if n in status])
    killed = counts.get("killed", 0)
    print(f"mutants: {len(status)}; " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    print(f"equivalent (bench/mutation_equivalent.txt): {len(equivalent)}")
    score = killed / considered if considered else float("nan")
    print(f"score: {killed}/{considered} = {score:.1%} of the non-equivalent mutants killed")
    for n in survivors:
        print(f"  {status[n]}: {n}   (mutmut show {n})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
