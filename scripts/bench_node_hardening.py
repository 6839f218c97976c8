#!/usr/bin/env python3
"""The running gait-phase node against hostile parameters and input: figures, not assertions.

The node runs as its own process (the installed ``gait_phase_node``); this process plays publisher, parameter
client and listener. It measures, in order:

1. after every refused ``model_path`` (crafted files with valid checksums, odd members, a deeply nested header,
   a FIFO, a folder), how many of 100 good samples the node answers (one at a time, each waited for);
2. its RSS (from /proc) at the start, after 100,000 JointState messages with distinct name tuples (sent in
   batches of 10, each batch answered before the next), and 2 s after a 10 s flood (as fast as this process
   publishes, distinct names and good samples mixed); then 100 good samples again, and RSS 1 s after them
   (the node has caught up: it answers a sample only once it has worked through the flood queued before it);
3. its exit status and stderr on SIGTERM while a flood is running, and the node's log lines on the freed heap
   it handed back to the system (when, how much, how long each trim took).

The model is trained on 30 s of the simulated walker; the good samples come from another seed of it.

    .venv/bin/python scripts/bench_node_hardening.py [--executor single]
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
os.environ.setdefault("ROS_DOMAIN_ID", str(101 + os.getpid() % 100))

import rclpy  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import UInt8  # noqa: E402

from ncd_ros.data.model_file import checksum  # noqa: E402
from ncd_ros.ros.messages import INPUT_QOS, MODE_QOS, time_message  # noqa: E402

BIN = Path(sys.executable).parent
NODE = "/gait/gait_phase_node"


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def crafted_files(model: Path, folder: Path) -> dict[str, Path]:
    with np.load(model, allow_pickle=False) as handle:
        contents = {name: handle[name] for name in handle.files}
    header = json.loads(contents.pop("header").tobytes())
    contents.pop("checksum")
    with zipfile.ZipFile(model) as handle:
        members = {name: handle.read(name) for name in handle.namelist()}

    def signed(name: str, changed: dict) -> Path:
        raw = json.dumps(changed).encode()
        path = folder / name
        np.savez(path, header=np.frombuffer(raw, np.uint8),
                 checksum=np.frombuffer(checksum(raw, contents).encode(), np.uint8), **contents)
        return path

    def zipped(name: str, parts: dict[str, bytes]) -> Path:
        with zipfile.ZipFile(folder / name, "w") as handle:
            for member, data in parts.items():
                handle.writestr(member, data)
        return folder / name
    cubic = dict(header, joint_names=[f"j{i}" for i in range(500)], transitions=[], channels=[
        {"name": "all", "joint_indices": list(range(500)), "basis": "constant+cubic", "n_modes": 2,
         "n_features": 167_668_501}])
    fifo = folder / "model.fifo"
    os.mkfifo(fifo)
    return {
        "velocity_taps 10**9": signed("taps.npz", dict(header, velocity_taps=10**9)),
        "sample_rate_hz 1e-300": signed("rate.npz", dict(header, sample_rate_hz=1e-300)),
        "cubic lift, 1,000 state coordinates": signed("cubic.npz", cubic),
        "string member": zipped("text.npz", {**members, "extra.npy": npy(np.array(["a", "b"]))}),
        "structured member": zipped("struct.npz", {**members, "extra.npy": npy(np.zeros(2, "f8,i4"))}),
        "header not .npy": zipped("raw.npz", {"header": members["header.npy"],
                                              **{k: v for k, v in members.items() if k != "header.npy"}}),
        "nested header": zipped("nested.npz", {"header.npy": npy(np.frombuffer(b"[" * 10**6 + b"]" * 10**6,
                                                                               np.uint8))}),
        "FIFO": fifo,
        "folder": folder,
    }


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


class Driver:
    def __init__(self) -> None:
        rclpy.init()
        self.node = rclpy.create_node("hardening_driver")
        self.publisher = self.node.create_publisher(JointState, "/joint_states", INPUT_QOS)
        self.answers = 0
        self.node.create_subscription(UInt8, "/gait/mode", self._count, MODE_QOS)
        self.parameters = self.node.create_client(SetParameters, f"{NODE}/set_parameters")
        self.stamp = 0.0

    def _count(self, _message: UInt8) -> None:
        self.answers += 1

    def spin_until(self, condition, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.01)
        return condition()

    def message(self, names: list[str], positions: np.ndarray) -> JointState:
        self.stamp += 0.01
        message = JointState(name=names, position=[float(p) for p in positions])
        message.header.stamp = time_message(self.stamp)
        return message

    def good_samples(self, names: list[str], positions: np.ndarray, count: int = 100) -> int:
        """Send ``count`` samples one at a time, each waited for (2 s): how many were answered."""
        answered = 0
        for row in positions[:count]:
            before = self.answers
            self.publisher.publish(self.message(names, row))
            answered += self.spin_until(lambda before=before: self.answers > before, 2.0)
        return answered

    def set_model_path(self, path: str) -> tuple[bool, str]:
        request = SetParameters.Request(parameters=[Parameter(name="model_path", value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value=path))])
        future = self.parameters.call_async(request)
        self.spin_until(future.done, 30.0)
        if not future.done():
            return False, "no answer within 30 s"
        result = future.result().results[0]
        return result.successful, result.reason


def main() -> int:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--executor", choices=("events", "single"), default="events",
                        help="the node's executor (default: events, the node's own default)")
    args = parser.parse_args()
    from ncd_ros.data.recording import Recording
    from ncd_ros.data.synth import synthesize_walk
    from ncd_ros.gait.training import GaitNCD

    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        model = folder / "model.npz"
        GaitNCD().fit(Recording(synthesize_walk(30.0, seed=0).joints, None, "synthetic")).model_.save(model)
        walk = synthesize_walk(20.0, seed=1).joints
        names, positions = list(walk.joint_names), walk.positions
        (folder / "crafted").mkdir()
        files = crafted_files(model, folder / "crafted")
        print(f"executor: {args.executor}")
        command = [str(BIN / "gait_phase_node"), "--executor", args.executor, "--ros-args",
                   "-p", f"model_path:={model}", "-p", "stale_timeout_ms:=60000"]
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        driver = Driver()
        try:
            if not driver.spin_until(lambda: driver.publisher.get_subscription_count() > 0
                                     and driver.parameters.service_is_ready(), 60.0):
                print("the node never came up", file=sys.stderr)
                return 1
            print(f"warm-up: {driver.good_samples(names, positions, 1000)} of 1000 good samples answered")
            print("\n| refused model_path | refused | reason (start) | good samples answered after |")
            print("|---|---|---|---|")
            for case, path in files.items():
                ok, reason = driver.set_model_path(str(path))
                answered = driver.good_samples(names, positions[1000:])
                cell = reason.split(": ", 1)[-1][:50].replace("|", "\\|")  # a dtype such as |V12 in a table cell
                print(f"| {case} | {'no' if ok else 'yes'} | {cell} | {answered}/100 |")
            start_mb = rss_mb(process.pid)
            started = time.monotonic()
            for batch in range(10_000):  # 100,000 distinct name tuples, 10 at a time (within the mode QoS depth)
                before = driver.answers
                for i in range(10):
                    driver.publisher.publish(driver.message([*names, f"x{batch * 10 + i}"], positions[i]))
                driver.spin_until(lambda before=before: driver.answers >= before + 10, 0.5)
            tuples_s = time.monotonic() - started
            after_tuples_mb = rss_mb(process.pid)
            sent, flood_end = 0, time.monotonic() + 10.0
            while time.monotonic() < flood_end:
                row = positions[sent % len(positions)]
                driver.publisher.publish(driver.message([*names, f"f{sent}"] if sent % 2 else names, row))
                sent += 1
                if sent % 200 == 0:
                    rclpy.spin_once(driver.node, timeout_sec=0)
            driver.spin_until(lambda: False, 2.0)
            after_flood_mb = rss_mb(process.pid)
            answered = driver.good_samples(names, positions[1000:])
            driver.spin_until(lambda: False, 1.0)
            caught_up_mb = rss_mb(process.pid)
            print(f"\nRSS: start {start_mb:.1f} MB; after 100,000 distinct name tuples ({tuples_s:.0f} s) "
                  f"{after_tuples_mb:.1f} MB ({after_tuples_mb - start_mb:+.1f}); after a 10 s flood of {sent} "
                  f"messages ({sent / 10:.0f}/s) {after_flood_mb:.1f} MB ({after_flood_mb - start_mb:+.1f}) 2 s "
                  f"after it, {caught_up_mb:.1f} MB ({caught_up_mb - start_mb:+.1f}) 1 s after the node answered "
                  f"the next good samples ({answered}/100)")
            flood_end = time.monotonic() + 1.0
            process.send_signal(signal.SIGTERM)
            while time.monotonic() < flood_end:
                driver.publisher.publish(driver.message(names, positions[0]))
            _, stderr = process.communicate(timeout=30)
            print(f"SIGTERM under a flood: exit {process.returncode}, traceback: {'Traceback' in stderr}")
            trims = [line.split("]: ", 1)[-1] for line in stderr.splitlines() if "returned freed heap" in line]
            print(f"heap returned to the system {len(trims)} times" + "".join(f"\n  {line}" for line in trims))
        finally:
            if process.poll() is None:
                process.kill()
            driver.node.destroy_node()
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
