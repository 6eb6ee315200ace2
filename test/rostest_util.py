"""Helpers for tests with real ROS processes: own domain per test, loopback only, clean stops."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from tdavq_ros.nodes.domain import claim_domain

BIN = Path(sys.executable).parent
_used: set[int] = set()


def new_domain() -> int:
    """A ROS_DOMAIN_ID no other test of this run has used and no other process on this machine
    holds (another suite, a benchmark: ``nodes/domain.py``); given back after the test."""
    d = claim_domain(exclude=_used)
    _used.add(d)
    return d


def ros_env(domain: int, extra: dict[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1"
    )
    env.update(extra or {})
    return env


class Proc:
    """A node process; ``stop()`` sends SIGINT, then SIGKILL, to this PID only."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        self.f = open(log, "w")
        self.p = subprocess.Popen(args, env=env, stdout=self.f, stderr=subprocess.STDOUT)

    def stop(self, timeout: float = 10.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        self.f.close()
        return self.p.returncode

    def output(self) -> str:
        if not self.f.closed:
            self.f.flush()
        return self.log.read_text()


def start(
    exe: str, ros_args: list[str], domain: int, log: Path, extra_env: dict[str, str] | None = None
) -> Proc:
    return Proc([str(BIN / exe), "--ros-args", *ros_args], ros_env(domain, extra_env), log)


@contextmanager
def probe_node(domain: int, name: str = "test_probe"):
    """A node in this process on the test's domain, with its own context and executor."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node(name, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        yield node, ex
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def spin_until(ex: SingleThreadedExecutor, cond: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
        if cond():
            return True
    return cond()


def matched(node: Any, ex: SingleThreadedExecutor, topic: str, timeout: float = 30) -> bool:
    """Spin until ``node`` sees a publisher of ``topic``. For a volatile topic the test reads
    from its first message (the planner's ``~/trial``): start the robot only after this, or a
    first trial of a few steps can be published before the subscription has matched."""
    return spin_until(ex, lambda: node.count_publishers(topic) >= 1, timeout)


def spin_for(ex: SingleThreadedExecutor, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.005)


#: after a service is found, how long to let discovery match this client's reply reader too:
#: rmw_fastrtps waits only max_blocking_time (100 ms) for it, then drops the reply ("failed to
#: send response (timeout): client will not receive response", ros2/rmw_fastrtps#704; seen
#: here once on a quiet machine: the ~/merge call never answered)
SETTLE = 0.5


def call(node: Any, ex: SingleThreadedExecutor, srv_type: Any, name: str, req: Any,
         timeout: float = 30.0) -> Any:  # fmt: skip
    """Call a service and wait for its answer; one client per node and service, kept (a new
    client is given SETTLE seconds to be discovered by the server before its first request)."""
    clients = node.__dict__.setdefault("_test_clients", {})
    cli = clients.get(name)
    if cli is None:
        cli = node.create_client(srv_type, name)
        assert cli.wait_for_service(timeout), f"{name}: no such service"
        spin_for(ex, SETTLE)
        clients[name] = cli
    fut = cli.call_async(req)
    assert spin_until(ex, fut.done, timeout), f"{name}: no answer in {timeout} s"
    return fut.result()
