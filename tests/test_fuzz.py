"""A standing fuzz test (issue 8, item 8): 1,000 random configs (seeded) and mutated bad inputs,
in a subprocess with a time limit. No crash, no panic text, no hang, and no non-finite signal in
a result reported as finished. AVSERVO_FUZZ_SEED picks another seed (the default is fixed, so CI
is reproducible); AVSERVO_FUZZ_N another count."""
import json
import os
import subprocess
import sys
from pathlib import Path

SEED = int(os.environ.get("AVSERVO_FUZZ_SEED", "20261214"))
N = int(os.environ.get("AVSERVO_FUZZ_N", "1000"))


def test_fuzz_random_and_mutated_configs():
    r = subprocess.run([sys.executable, str(Path(__file__).with_name("fuzz_configs.py")), str(SEED), str(N)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"fuzz run exited {r.returncode} (seed {SEED}): {r.stderr[-2000:]}"
    for bad in ("panicked", "RUST_BACKTRACE", "internal error"):
        assert bad not in r.stderr, f"seed {SEED}: {bad!r} in stderr: {r.stderr[-2000:]}"
    s = json.loads(r.stdout.strip().splitlines()[-1])
    print(s)
    assert s["valid"] + s["refused"] >= N and s["n"] == N
    assert s["valid"] > N // 2, f"only {s['valid']} of {N} random configs were valid: the generator is off"
    assert s["finished"] > 0 and s["mutated"] > 100
    assert not s["problems"], f"seed {SEED}: {s['problems']}"
