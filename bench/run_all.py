"""`make bench`: every benchmark of the bench, one after the other, printing what it measured."""
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent
SCRIPTS = ["bench_physics.py", "bench_levitation.py", "bench_lockstep.py", "bench_recorder.py", "bench_relay.py",
           "bench_qualify.py", "bench_foxglove.py", "bench_campaign.py"]

failed = []
for name in SCRIPTS:
    path = HERE / name
    if not path.exists():
        print(f"== {name}: missing ==")
        failed.append(name)
        continue
    print(f"\n>>> python bench/{name}", flush=True)
    if subprocess.call([sys.executable, str(path)]) != 0:
        failed.append(name)
if failed:
    print(f"\nbenchmarks that failed or are missing: {', '.join(failed)}")
    sys.exit(1)
