#!/usr/bin/env python3
"""Loading any model file is bounded: time and peak memory of a load over crafted files of up to 10 MB.

Each case is loaded in a fresh process (so its peak RSS is its own); the table gives wall time, peak RSS, the
peak over a process that only imported the package (the same baseline process, this run), and the outcome
(the first words of the error, or "loaded"). The cases are what an attacker or a damaged disk can hand the
loader: gait and SLIP files with valid checksums and huge declared sizes or absurd coefficients, a deeply nested
header, odd member types, a zip bomb, a bzip2 member that lies about its size, a central directory of 90,000
members, random bytes, a FIFO. The gait and SLIP models the crafted files start from are trained here on
simulated data (no recording needed).

    .venv/bin/python scripts/bench_model_load.py [--markdown]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from ncd_ros.data.model_file import checksum  # noqa: E402

LIMIT_BYTES = 10 * 2**20
PROBE = r"""
import json, resource, sys, time
from ncd_ros.errors import ModelFileError
from ncd_ros.gait.model import GaitModel
from ncd_ros.slip.model import HybridKoopmanModel
kind, path = sys.argv[1], sys.argv[2]
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
started = time.perf_counter()
try:
    (GaitModel if kind == "gait" else HybridKoopmanModel).load(path) if path != "-" else None
    outcome = "loaded"
except ModelFileError as error:
    outcome = "refused: " + str(error).split(": ", 1)[1][:60]
seconds = time.perf_counter() - started
print(json.dumps({"seconds": seconds, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "import_peak_mb": before / 1024, "outcome": outcome}))
"""


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def archive(path: Path, members: dict[str, bytes], compression: int = zipfile.ZIP_STORED) -> Path:
    with zipfile.ZipFile(path, "w", compression=compression) as handle:
        for name, data in members.items():
            handle.writestr(name, data)
    return path


def signed(path: Path, header: dict, arrays: dict[str, np.ndarray]) -> Path:
    """A file with a valid checksum over whatever it holds."""
    raw = json.dumps(header).encode()
    return archive(path, {"header.npy": npy(np.frombuffer(raw, np.uint8)),
                          "checksum.npy": npy(np.frombuffer(checksum(raw, arrays).encode(), np.uint8)),
                          **{f"{name}.npy": npy(array) for name, array in arrays.items()}})


def parts(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    with np.load(path, allow_pickle=False) as handle:
        contents = {name: handle[name] for name in handle.files}
    stored = contents.pop("header")
    header = json.loads(str(stored) if stored.dtype.kind == "U" else stored.tobytes())
    contents.pop("checksum", None)
    return header, contents


def train_models(folder: Path) -> tuple[Path, Path]:
    from ncd_ros.data.recording import Recording
    from ncd_ros.data.synth import synthesize_walk
    from ncd_ros.gait.training import GaitNCD
    from ncd_ros.slip.expert import simulate_raibert
    from ncd_ros.slip.learn import train

    gait = folder / "gait.npz"
    GaitNCD().fit(Recording(synthesize_walk(30.0, seed=0).joints, None, "synthetic")).model_.save(gait)
    slip = folder / "slip.npz"
    train(simulate_raibert(30.0, seed=0)).save(slip)
    return gait, slip


def gait_cases(good: Path, folder: Path) -> dict[str, Path]:
    header, arrays = parts(good)
    cases = {"gait: the trained model": good}
    huge = dict(header, joint_names=[f"j{i}" for i in range(500)], transitions=[], position_reference=[], channels=[
        {"name": "all", "joint_indices": list(range(500)), "basis": "constant+linear+cubic", "n_modes": 8,
         "n_features": 167_668_501}])
    cases["gait: cubic lift of 1,000 state coordinates (valid checksum)"] = signed(folder / "g_cubic.npz", huge, {})
    wide = dict(header, joint_names=[f"j{i}" for i in range(64)], transitions=[], position_reference=[], channels=[
        {"name": "all", "joint_indices": list(range(64)), "basis": "constant+linear+cubic", "n_modes": 8,
         "n_features": 357_889}])
    cases["gait: cubic lift of 128 state coordinates (valid checksum)"] = signed(folder / "g_wide.npz", wide, {})
    cases["gait: velocity_taps 10**9 (valid checksum)"] = signed(
        folder / "g_taps.npz", dict(header, velocity_taps=10**9), arrays)
    absurd = dict(arrays, channel0_weights=np.full_like(arrays["channel0_weights"], 1e300))
    cases["gait: weights of 1e300 (valid checksum)"] = signed(folder / "g_weights.npz", header, absurd)
    cases["gait: 8 MB string member"] = archive(folder / "g_text.npz", {
        "header.npy": npy(np.frombuffer(json.dumps(header).encode(), np.uint8)),
        "extra.npy": npy(np.full(2**19, "abcd"))})
    cases["gait: 8 MB float member the header does not describe (valid checksum)"] = signed(
        folder / "g_extra.npz", header, dict(arrays, extra=np.zeros(2**20)))
    cases["gait: header nested 4,000,000 deep"] = archive(folder / "g_nested.npz", {
        "header.npy": npy(np.frombuffer(b"[" * 4_000_000 + b"]" * 4_000_000, np.uint8))})
    return cases


def slip_cases(good: Path, folder: Path) -> dict[str, Path]:
    header, arrays = parts(good)
    cases = {"slip: the trained model": good}
    cases["slip: 10**6 modes declared (valid checksum)"] = signed(
        folder / "s_modes.npz", dict(header, n_modes=10**6), arrays)
    cases["slip: cubic basis (valid checksum)"] = signed(
        folder / "s_basis.npz", dict(header, basis="constant+linear+cubic+trig:2"), arrays)
    return cases


def common_cases(folder: Path) -> dict[str, Path]:
    cases = {}
    shape_header = io.BytesIO()
    np.lib.format.write_array_header_1_0(shape_header, {"descr": "<f8", "fortran_order": False, "shape": (10**13,)})
    cases["any: 80 TB array declared"] = archive(folder / "a_huge.npz", {"header.npy": shape_header.getvalue()})
    bomb = folder / "a_bomb.npz"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as handle, \
            handle.open("header.npy", "w", force_zip64=True) as member:
        for _ in range(1024):
            member.write(bytes(2**20))
    cases["any: zip bomb (1 GB unpacked)"] = bomb
    cases["any: bzip2 member of 512 MB declaring 100 bytes"] = lying_bzip2(folder / "a_bzip2.npz", 2**29, 100)
    cases["any: 90,000 members"] = archive(folder / "a_members.npz", {f"{i}.npy": b"" for i in range(90_000)})
    random = folder / "a_random.npz"
    random.write_bytes(np.random.default_rng(0).bytes(LIMIT_BYTES))
    cases["any: 10 MB of random bytes"] = random
    fifo = folder / "a_fifo.npz"
    os.mkfifo(fifo)
    cases["any: a FIFO"] = fifo
    return cases


def lying_bzip2(path: Path, size: int, declared: int) -> Path:
    """One bzip2 member of ``size`` zero bytes whose local and central headers declare ``declared``: the unpacked
    total in the directory passes any bound, and zipfile unpacks a bzip2 block whole, whatever it declares."""
    archive(path, {"header.npy": bytes(size)}, compression=zipfile.ZIP_BZIP2)
    data = bytearray(path.read_bytes())
    central = data.index(b"PK\x01\x02")
    data[22:26] = data[central + 24:central + 28] = declared.to_bytes(4, "little")  # uncompressed size fields
    path.write_bytes(bytes(data))
    return path


def measure(kind: str, path: Path | str) -> dict:
    result = subprocess.run([sys.executable, "-c", PROBE, kind, str(path)], capture_output=True, text=True,
                            timeout=120, cwd=REPO)
    if result.returncode != 0:
        return {"seconds": float("nan"), "peak_mb": float("nan"), "import_peak_mb": float("nan"),
                "outcome": f"CRASHED: {result.stderr.strip().splitlines()[-1][:60]}"}
    return json.loads(result.stdout)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        gait, slip = train_models(folder)
        cases = [("gait", name, path) for name, path in gait_cases(gait, folder).items()]
        cases += [("slip", name, path) for name, path in slip_cases(slip, folder).items()]
        cases += [(kind, f"{name} [{kind}]", path) for name, path in common_cases(folder).items()
                  for kind in ("gait", "slip")]
        baseline = measure("gait", "-")
        rows = []
        for kind, name, path in cases:
            size = Path(path).stat().st_size if Path(path).is_file() else 0
            assert size <= LIMIT_BYTES, (name, size)
            rows.append((name, size, measure(kind, path)))
    sep = " | " if args.markdown else "  "
    header = ["case", "file kB", "load s", "peak RSS MB", "over baseline MB", "outcome"]
    print(f"baseline process (imports only): peak RSS {baseline['peak_mb']:.0f} MB")
    if args.markdown:
        print("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
    for name, size, figures in rows:
        cells = [name, f"{size / 1024:.0f}", f"{figures['seconds']:.3f}", f"{figures['peak_mb']:.0f}",
                 f"{figures['peak_mb'] - baseline['peak_mb']:+.0f}", figures["outcome"]]
        print(("| " if args.markdown else "") + sep.join(cells) + (" |" if args.markdown else ""))
    worst_s = max(f["seconds"] for _, _, f in rows)
    worst_mb = max(f["peak_mb"] for _, _, f in rows)
    print(f"worst: {worst_s:.3f} s, peak RSS {worst_mb:.0f} MB "
          f"({worst_mb - baseline['peak_mb']:+.0f} MB over baseline)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
