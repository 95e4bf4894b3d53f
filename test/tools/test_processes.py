"""Node processes started by a tool end on every exit path: the ProcessGroup itself, and
real tools (dia10-bench io, dia10-bench perception) made to fail, or stopped by SIGTERM,
while their nodes run. Each run carries a tag in its environment, which its node processes
inherit, so the test finds any process of it that is left."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import uuid

import pytest
from ros_harness import ROOT
import yaml

from dia10_avoidance.tools._processes import ProcessGroup

TAG = 'DIA10_TEST_PROCESS_TAG'


def tagged(tag: str) -> dict[int, str]:
    """pid -> command line of every live process whose environment carries the tag."""
    out = {}
    needle = f'{TAG}={tag}'.encode()
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if needle in (entry / 'environ').read_bytes().split(b'\0'):
                stat = (entry / 'stat').read_text()
                if stat.rsplit(')', 1)[1].split()[0] != 'Z':  # a zombie has ended
                    out[int(entry.name)] = (entry / 'cmdline').read_bytes().replace(
                        b'\0', b' ').decode(errors='replace')
        except OSError:
            continue
    return out


def wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise TimeoutError(f'no {what} within {timeout} s')


def tool(tag: str, *args: str) -> subprocess.Popen:
    env = dict(os.environ, **{TAG: tag})
    return subprocess.Popen([sys.executable, '-m', 'dia10_avoidance.tools.bench', *args],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


# A background job of a non-interactive shell starts with SIGINT ignored, and Python then
# keeps it ignored: the sleeper asks for the default handling, as a node's rclpy does.
SLEEPER = ('import signal, time\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n'
           'print("ready", flush=True)\ntime.sleep(60)\n')
STUBBORN = 'import signal, time\nfor s in (signal.SIGINT, signal.SIGTERM):\n' \
           '    signal.signal(s, signal.SIG_IGN)\nprint("ready", flush=True)\ntime.sleep(60)\n'


def test_an_exception_in_the_block_ends_every_process_even_a_stubborn_one(monkeypatch):
    tag = uuid.uuid4().hex
    monkeypatch.setenv(TAG, tag)
    said = []
    with pytest.raises(RuntimeError, match='boom'), ProcessGroup(0.5, said.append) as group:
        # both wait to be running before the exception: a SIGINT that lands while an
        # interpreter is still starting (on a loaded machine, for more than the 0.5 s grace)
        # is not yet a KeyboardInterrupt
        sleeper = group.start('sleeper', [sys.executable, '-c', SLEEPER],
                              stdout=subprocess.PIPE)
        stubborn = group.start('stubborn', [sys.executable, '-c', STUBBORN],
                               stdout=subprocess.PIPE)
        assert sleeper.stdout.readline().strip() == b'ready'
        assert stubborn.stdout.readline().strip() == b'ready'
        assert len(tagged(tag)) == 2
        raise RuntimeError('boom')
    assert tagged(tag) == {}
    codes = {s.name: s.proc.returncode for s in group.started}
    # SIGINT ends the sleeper: by the signal, or with exit code 1 when it lands while the
    # interpreter is still starting (its KeyboardInterrupt is then not re-raised as SIGINT)
    assert codes['sleeper'] in (-signal.SIGINT, 1) and codes['stubborn'] == -signal.SIGKILL
    assert said[0] == 'stopping sleeper, stubborn (an exception)'
    assert 'stubborn still running: sending SIGKILL' in said


def test_a_process_that_ends_on_its_own_is_reported(tmp_path):
    with ProcessGroup() as group:
        group.start('quick', [sys.executable, '-c', 'raise SystemExit(3)'],
                    log=tmp_path / 'quick.log')
        wait_for(group.exited, 10.0, 'exit')
        with pytest.raises(RuntimeError, match='quick exited with code 3; see here'):
            group.check('here')


@pytest.mark.ros
def test_bench_io_whose_bridge_fails_at_start_leaves_no_process(tmp_path):
    doc = yaml.safe_load((ROOT / 'config' / 'dia10.yaml').read_text())
    doc['hsc_bridge']['ros__parameters']['late_after'] = 5.0  # above its range: exits (2)
    profile = tmp_path / 'bad_bridge.yaml'
    profile.write_text(yaml.safe_dump(doc))
    tag = uuid.uuid4().hex
    bench = tool(tag, 'io', '--duration', '1', '--profile', str(profile))
    out, _ = bench.communicate(timeout=120)
    assert bench.returncode != 0
    assert 'hsc_bridge exited with code 2' in out, out
    assert tagged(tag) == {}  # mock_nx100 too was stopped


@pytest.mark.ros
def test_bench_io_stopped_by_sigterm_while_its_nodes_run_leaves_no_process():
    tag = uuid.uuid4().hex
    bench = tool(tag, 'io', '--duration', '60')
    try:
        nodes = wait_for(lambda: [c for c in tagged(tag).values()
                                  if 'dia10_avoidance.nodes.' in c] if sum(
            'dia10_avoidance.nodes.' in c for c in tagged(tag).values()) == 2 else None,
            60.0, 'both nodes of the bench')
        bench.send_signal(signal.SIGTERM)
        bench.communicate(timeout=60)
    finally:
        if bench.poll() is None:
            bench.kill()
    assert len(nodes) == 2 and bench.returncode != 0
    assert tagged(tag) == {}


@pytest.mark.ros
def test_bench_perception_whose_node_dies_leaves_no_process():
    tag = uuid.uuid4().hex
    bench = tool(tag, 'perception', '--frames', '1', '--memory-frames', '0',
                 '--latency-frames', '100000', '--latency-resolution', '320x240')
    try:
        pid = wait_for(lambda: next((p for p, c in tagged(tag).items()
                                     if 'dia10_avoidance.nodes.cloud_filter' in c), None),
                       240.0, 'cloud_filter of the bench')
        wait_for(lambda: any('dia10_avoidance.nodes.depth_ingest' in c
                             for c in tagged(tag).values()), 60.0, 'depth_ingest')
        os.kill(pid, signal.SIGKILL)  # the run fails while depth_ingest is running
        out, _ = bench.communicate(timeout=120)
    finally:
        if bench.poll() is None:
            bench.kill()
    assert bench.returncode != 0
    assert 'cloud_filter exited with code -9' in out, out[-2000:]
    assert tagged(tag) == {}


def test_a_sigterm_while_a_process_is_being_started_still_ends_it(monkeypatch):
    """The signal lands after the child exists but before Popen has returned (on a loaded
    machine the parent waits on the child's exec for a while): the group must know of it."""
    tag = uuid.uuid4().hex
    monkeypatch.setenv(TAG, tag)
    real_popen = subprocess.Popen

    def popen_then_sigterm(*args, **kwargs):
        proc = real_popen(*args, **kwargs)
        signal.raise_signal(signal.SIGTERM)  # as if it came while Popen still ran
        return proc

    monkeypatch.setattr(subprocess, 'Popen', popen_then_sigterm)
    with pytest.raises(SystemExit) as ended, ProcessGroup(0.5) as group:
        group.start('sleeper', [sys.executable, '-c', SLEEPER], stdout=subprocess.PIPE)
        pytest.fail('the SIGTERM was not delivered once the process was registered')
    assert ended.value.code == 128 + signal.SIGTERM
    assert [s.name for s in group.started] == ['sleeper']
    assert tagged(tag) == {}


def test_a_second_sigterm_does_not_cut_the_stop_short(monkeypatch):
    tag = uuid.uuid4().hex
    monkeypatch.setenv(TAG, tag)
    said = []
    with pytest.raises(SystemExit), ProcessGroup(0.5, said.append) as group:
        stubborn = group.start('stubborn', [sys.executable, '-c', STUBBORN],
                               stdout=subprocess.PIPE)
        assert stubborn.stdout.readline().strip() == b'ready'
        real_signal = group._signal

        def signal_then_sigterm(s, sig):
            real_signal(s, sig)
            if sig == signal.SIGINT:
                signal.raise_signal(signal.SIGTERM)  # a second SIGTERM during the stop

        monkeypatch.setattr(group, '_signal', signal_then_sigterm)
        signal.raise_signal(signal.SIGTERM)
    assert 'SIGTERM while stopping: still stopping' in said
    assert group.started[0].proc.returncode == -signal.SIGKILL
    assert tagged(tag) == {}
