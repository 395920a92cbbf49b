"""Checkpoints that write only what changed: chunks, the write hint, damage, full disk, format 1."""

import hashlib
import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from runs import ROOT

from jax_mario.replay.buffer import ReplayBuffer, ring_rows
from jax_mario.replay.frames import FrameReplayBuffer
from jax_mario.replay.prioritized import PrioritizedReplay
from jax_mario.storage import chunkstore
from jax_mario.storage.checkpoint import load_checkpoint, save_checkpoint
from jax_mario.storage.files import FileError

SHAPE = (4, 6, 6)
LEARNER = {"w": np.arange(6.0), "b": np.ones(3, np.float32)}  # any pytree: a small stand-in
MAKERS = {
    "stacks": lambda seed: ReplayBuffer(60, SHAPE, seed, n_step=2),
    "frames": lambda seed: FrameReplayBuffer(60, SHAPE, seed, n_step=2),
    "prioritized": lambda seed: PrioritizedReplay(FrameReplayBuffer(60, SHAPE, seed, n_step=2)),
}


@pytest.fixture
def small_chunks(monkeypatch):
    """Chunks of a few rows, so that the buffers here span many of them."""
    monkeypatch.setattr(chunkstore, "CHUNK_BYTES", 300)
    monkeypatch.setattr(chunkstore, "MAX_CHUNK_ROWS", 7)


def feed(buf, steps: int, seed: int, length: int = 9) -> None:
    r = np.random.default_rng(seed)
    for t in range(steps):
        if t % length == 0:
            buf.begin_episode(np.stack([r.integers(0, 256, SHAPE[1:], dtype=np.uint8)] * SHAPE[0]))
        buf.record(int(r.integers(5)), float(r.normal()), r.integers(0, 256, SHAPE, dtype=np.uint8),
                   t % length == length - 1, False)


def same_state(a, b) -> None:
    (xa, ma), (xb, mb) = a.state(), b.state()
    assert json.dumps(ma) == json.dumps(mb) and sorted(xa) == sorted(xb)
    for key in xa:
        assert xa[key].dtype == xb[key].dtype and np.array_equal(xa[key], xb[key]), key


def manifest(run_dir) -> dict:
    root = run_dir / "checkpoint"
    return json.loads((root / (root / "latest").read_text() / "manifest.json").read_text())


def chunk_files(run_dir) -> set:
    return {p.name for p in (run_dir / "checkpoint" / "chunks").iterdir()}


# -- the chunk store -----------------------------------------------------------------------------


@pytest.mark.parametrize("array", [np.arange(50, dtype=np.int64), np.zeros((0, 3), np.float32), np.float64(2.5),
                                   np.arange(300, dtype=np.uint8).reshape(25, 3, 4), np.ones(3, bool)])
def test_arrays_round_trip_through_chunks(tmp_path, small_chunks, array):
    entry, writes = chunkstore.plan_array(tmp_path, "x", array)
    for pending in writes:
        chunkstore.write_chunk(tmp_path, pending)
    assert len(entry["chunks"]) == max(1, -(-np.shape(array)[0] // entry["chunk_rows"]) if np.ndim(array) else 1)
    out = chunkstore.read_array(tmp_path, "x", json.loads(json.dumps(entry)))
    assert out.dtype == np.asarray(array).dtype and np.array_equal(out, array)


def test_an_unchanged_chunk_keeps_its_name_and_is_not_written_again(tmp_path, small_chunks):
    a = np.arange(40, dtype=np.int64)
    entry, writes = chunkstore.plan_array(tmp_path, "x", a)
    for pending in writes:
        chunkstore.write_chunk(tmp_path, pending)
    a[20] = -1  # in the fourth chunk of 7 rows
    again, writes = chunkstore.plan_array(tmp_path, "x", a)
    assert [w.file for w in writes] == [again["chunks"][2]["file"]]
    assert [c["file"] for i, c in enumerate(again["chunks"]) if i != 2] == \
        [c["file"] for i, c in enumerate(entry["chunks"]) if i != 2]


def test_ring_rows():
    assert ring_rows(3, 4, 10) == [(3, 7)]
    assert ring_rows(8, 4, 10) == [(8, 10), (0, 2)]
    assert ring_rows(5, 10, 10) == ring_rows(0, 99, 10) == [(0, 10)]
    assert ring_rows(4, 0, 10) == [(4, 4)]


@pytest.mark.parametrize("kind", ["stacks", "frames"])
def test_rows_written_since_a_mark(kind):
    buf = MAKERS[kind](0)
    feed(buf, 50, seed=1)
    mark = buf.write_mark()
    feed(buf, 20, seed=2)  # the 60-transition ring wraps
    rows, n = buf.rows_written_since(mark), buf.added - mark[1]
    assert n >= 15 and set(rows) == set(buf.RING_ARRAYS) | {"action", "reward", "done", "horizon"} | (
        {"frames", "prev"} if kind == "frames" else set())
    written = {i for a, b in rows["action"] for i in range(a, b)}
    assert written == {(mark[2] + j) % 60 for j in range(n)} and all(rows[k] == rows["action"] for k in buf.RING_ARRAYS)
    if kind == "frames":
        frames = {i for a, b in rows["frames"] for i in range(a, b)}
        assert frames == {k % buf.frames_capacity for k in range(mark[3], buf.written)}
        assert rows["prev"] == rows["frames"]
    other = MAKERS[kind](0)
    other.load_state(*buf.state())
    assert other.rows_written_since(other.write_mark()) is not None
    assert other.rows_written_since(mark) is None  # loaded: every row may differ from the mark's


# -- incremental checkpoints ---------------------------------------------------------------------


@pytest.mark.parametrize("kind", list(MAKERS))
def test_the_hint_gives_the_manifest_hashing_everything_gives(tmp_path, small_chunks, kind, monkeypatch):
    """Saved incrementally (hint: rows written since the last save) and from scratch (every
    chunk hashed) after each of a series of feeds, a load and a wrap: the same manifests."""
    buf, fresh, hashed, encode = MAKERS[kind](0), 0, [], chunkstore.encode
    monkeypatch.setattr(chunkstore, "encode", lambda *a: hashed.append(a[0]) or encode(*a))
    for i, steps in enumerate([5, 30, 1, 0, 70, 13, 200]):
        feed(buf, steps, seed=i)
        if i == 4:  # a resume in the middle: the hint comes from the loaded checkpoint
            buf = MAKERS[kind](3)
            load_checkpoint(tmp_path / "inc", LEARNER, buf)
            feed(buf, 7, seed=99)
        before = chunk_files(tmp_path / "inc") if i else set()
        save_checkpoint(tmp_path / "inc", i, LEARNER, buf, {"i": i}, {"obs": np.full((2, 3), i)})
        incremental, hashed[:] = len(hashed), []
        fresh += 1
        save_checkpoint(tmp_path / f"full{fresh}", i, LEARNER, buf, {"i": i}, {"obs": np.full((2, 3), i)})
        if i in (2, 3, 5):  # a hint: only the chunks the few new rows touch are hashed
            assert incremental < len(hashed) / 2, (incremental, len(hashed))
        hashed[:] = []
        assert manifest(tmp_path / "inc") == manifest(tmp_path / f"full{fresh}")
        assert chunk_files(tmp_path / "inc") == chunkstore.referenced(manifest(tmp_path / "inc"))
        if i == 2:  # one new step: a few chunks
            assert 0 < len(chunk_files(tmp_path / "inc") - before) <= 12
        other = MAKERS[kind](5)
        load_checkpoint(tmp_path / "inc", LEARNER, other)
        same_state(buf, other)
    assert sorted(p.name for p in (tmp_path / "inc" / "checkpoint").iterdir()) == ["chunks", "latest",
                                                                                  "step-0000000006"]


def test_a_hint_is_not_trusted_when_latest_moved_or_a_chunk_went(tmp_path, small_chunks):
    buf = MAKERS["frames"](0)
    feed(buf, 40, seed=0)
    save_checkpoint(tmp_path, 1, LEARNER, buf, {}, {})
    entries = manifest(tmp_path)["arrays"]["replay_frames"]["chunks"]
    (tmp_path / "checkpoint" / "chunks" / entries[0]["file"]).unlink()  # behind the saver's back
    feed(buf, 2, seed=1)
    save_checkpoint(tmp_path, 2, LEARNER, buf, {}, {})
    other = MAKERS["frames"](1)
    load_checkpoint(tmp_path, LEARNER, other)  # the chunk was rewritten, not reused
    same_state(buf, other)


# -- damage and failures -------------------------------------------------------------------------


@pytest.mark.parametrize("damage, message", [
    ("delete", "no such file"),
    ("truncate", "truncated or damaged: 50 bytes"),
    ("flip", "damaged: its blake2b digest does not match the manifest"),
])
def test_a_damaged_chunk_is_refused_naming_the_file(tmp_path, small_chunks, damage, message):
    buf = MAKERS["stacks"](0)
    feed(buf, 30, seed=0)
    save_checkpoint(tmp_path, 1, LEARNER, buf, {}, {})
    path = tmp_path / "checkpoint" / "chunks" / manifest(tmp_path)["arrays"]["replay_obs"]["chunks"][2]["file"]
    if damage == "delete":
        path.unlink()
    elif damage == "truncate":
        path.write_bytes(path.read_bytes()[:50])
    else:
        data = bytearray(path.read_bytes())
        data[-5] ^= 1
        path.write_bytes(bytes(data))
    with pytest.raises(FileError) as e:
        load_checkpoint(tmp_path, LEARNER, MAKERS["stacks"](0))
    assert str(e.value).startswith(f"{path}: ") and message in str(e.value) and "\n" not in str(e.value)


def test_a_chunk_that_is_not_npy_is_refused_even_when_its_digest_matches(tmp_path):
    array = np.arange(12, dtype=np.int32)
    entry, writes = chunkstore.plan_array(tmp_path, "x", array)
    path = chunkstore.write_chunk(tmp_path, writes[0])
    path.write_bytes(b"x" * entry["chunks"][0]["bytes"])
    entry["chunks"][0]["digest"] = hashlib.blake2b(path.read_bytes(), digest_size=16).hexdigest()
    with pytest.raises(FileError, match=f"^{path}: not an npy file$"):
        chunkstore.read_array(tmp_path, "x", entry)
    entry, writes = chunkstore.plan_array(tmp_path, "x", array.astype(np.int64))  # another dtype
    chunkstore.write_chunk(tmp_path, writes[0])
    entry["dtype"] = "<i4"
    with pytest.raises(FileError, match=r"holds int64\[12\], the manifest says int32\[12\]"):
        chunkstore.read_array(tmp_path, "x", entry)


def test_a_format_1_checkpoint_still_loads(tmp_path):
    """The layout before chunks: every array an npy file in the step directory."""
    from flax import serialization

    buf = MAKERS["frames"](0)
    feed(buf, 40, seed=0)
    folder = tmp_path / "checkpoint" / "step-0000000040"
    folder.mkdir(parents=True)
    (folder / "learner.msgpack").write_bytes(serialization.to_bytes(LEARNER))
    arrays, meta = buf.state()
    for key, value in {**{f"replay_{k}": v for k, v in arrays.items()}, "array_obs": np.ones(3)}.items():
        np.save(folder / f"{key}.npy", value, allow_pickle=False)
    meta["arrays"] = sorted(arrays)
    (folder / "progress.json").write_text(json.dumps({"format": 1, "step": 40, "replay": meta,
                                                      "progress": {"steps": 40}, "arrays": ["obs"]}))
    (tmp_path / "checkpoint" / "latest").write_text("step-0000000040")
    other = MAKERS["frames"](1)
    loaded = load_checkpoint(tmp_path, LEARNER, other)
    assert loaded["step"] == 40 and np.array_equal(loaded["arrays"]["obs"], np.ones(3))
    same_state(buf, other)
    feed(other, 3, seed=1)  # and the next save writes format 2 beside it, then drops it
    save_checkpoint(tmp_path, 43, LEARNER, other, {}, {})
    assert not folder.exists() and manifest(tmp_path)["format"] == 2


def test_a_failed_publish_keeps_the_previous_checkpoint(tmp_path, small_chunks, monkeypatch):
    buf = MAKERS["frames"](0)
    feed(buf, 30, seed=0)
    save_checkpoint(tmp_path, 1, LEARNER, buf, {}, {})
    kept = chunk_files(tmp_path)
    write = chunkstore.atomic_write

    def failing(path, data):
        if path.name == "latest":
            raise OSError(28, "No space left on device")
        write(path, data)

    monkeypatch.setattr(chunkstore, "atomic_write", failing)
    feed(buf, 10, seed=1)
    with pytest.raises(FileError, match=r"checkpoint/latest: cannot write \(No space left on device\)"):
        save_checkpoint(tmp_path, 2, LEARNER, buf, {}, {})
    assert chunk_files(tmp_path) == kept
    assert sorted(p.name for p in (tmp_path / "checkpoint").iterdir()) == ["chunks", "latest", "step-0000000001"]
    assert load_checkpoint(tmp_path, LEARNER, MAKERS["frames"](1))["step"] == 1


FULL_DISK = """
import resource, sys
import numpy as np
from pathlib import Path
from jax_mario.storage.checkpoint import load_checkpoint, save_checkpoint
from jax_mario.storage.files import FileError
from jax_mario.replay.buffer import ReplayBuffer

run, learner = Path(sys.argv[1]), {"w": np.zeros(4)}
buf = ReplayBuffer(200, (4, 84, 84), 0)  # a 28,224-byte row
obs = np.random.default_rng(0).integers(0, 256, (4, 84, 84), dtype=np.uint8)
for _ in range(20):
    buf.add(obs, 1, 0.5, obs, False)
save_checkpoint(run, 1, learner, buf, {}, {})  # the obs chunks: 20 rows, 565 KB
resource.setrlimit(resource.RLIMIT_FSIZE, (1_000_000, resource.RLIM_INFINITY))
for _ in range(30):
    buf.add(obs + 1, 2, 0.5, obs, False)
try:
    save_checkpoint(run, 2, learner, buf, {}, {})  # 50 rows: 1.4 MB, past the limit
except FileError as e:
    print(e)
restored = ReplayBuffer(200, (4, 84, 84), 1)
print(load_checkpoint(run, learner, restored)["step"], len(restored))
"""


def test_a_full_disk_keeps_the_previous_checkpoint_and_says_what_was_needed(tmp_path):
    """RLIMIT_FSIZE makes the second checkpoint's writes fail with EFBIG (Python ignores SIGXFSZ)."""
    script = tmp_path / "full.py"
    script.write_text(textwrap.dedent(FULL_DISK))
    run = tmp_path / "run"
    out = subprocess.run([sys.executable, str(script), str(run)], capture_output=True, text=True, timeout=300,
                         cwd=ROOT)
    assert out.returncode == 0, out.stderr
    error, loaded = out.stdout.strip().splitlines()
    assert "/checkpoint/chunks/replay_" in error and ": cannot write (File too large); this checkpoint needed" in error
    needed = int(error.split("needed ")[1].split(" bytes")[0].replace(",", ""))
    assert needed > 2 * 1_400_000  # obs and next_obs, 50 rows each
    assert loaded == "1 20"
    root = run / "checkpoint"
    assert sorted(p.name for p in root.iterdir()) == ["chunks", "latest", "step-0000000001"]
    assert chunk_files(run) == chunkstore.referenced(manifest(run))


KILLED = """
import sys
import numpy as np
from pathlib import Path
from jax_mario.storage import chunkstore
from jax_mario.storage.checkpoint import save_checkpoint
sys.path[:0] = sys.argv[2:]  # this test module and the tests/ helpers it imports
from test_chunkstore import LEARNER, MAKERS, feed

chunkstore.CHUNK_BYTES, chunkstore.MAX_CHUNK_ROWS = 2000, 20  # many chunk files a checkpoint
buf = MAKERS["frames"](0)
for step in range(1, 10**6):
    feed(buf, 10, seed=step)
    save_checkpoint(Path(sys.argv[1]), step, LEARNER, buf, {"step": step}, {})
    print(step, flush=True)
"""


@pytest.mark.parametrize("delay", [0.3, 0.55, 0.8])
def test_a_kill_at_any_moment_leaves_a_checkpoint_that_loads(tmp_path, delay):
    """SIGKILL a process that checkpoints in a loop; what latest names loads, exactly as saved."""
    script = tmp_path / "killed.py"
    script.write_text(textwrap.dedent(KILLED))
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, str(script), str(run), str(Path(__file__).parent), str(ROOT / "tests")],
                            cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "1"  # started: the first checkpoint is complete
    time.sleep(delay)
    proc.kill()
    proc.communicate()
    restored = MAKERS["frames"](1)
    step = load_checkpoint(run, LEARNER, restored)["step"]
    reference = MAKERS["frames"](0)
    for s in range(1, step + 1):
        feed(reference, 10, seed=s)
    same_state(reference, restored)


# -- the benchmark -------------------------------------------------------------------------------


def test_bench_checkpoint_small(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "bin" / "bench.py"), "checkpoint", "--buffer-size", "20000",
                          "--new-steps", "2000", "--dir", str(tmp_path), "--json"],
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    for key in ("ratio", "incremental_seconds", "incremental_bytes", "full_seconds", "full_bytes",
                "hash_all_seconds", "new_data_bytes", "learner_bytes", "bytes_over_needed"):
        assert key in res, key
    assert res["incremental_bytes"] < res["full_bytes"] / 2 and res["full_bytes"] > 20000 * 7000
    assert res["bytes_over_needed"] < 2 and list(tmp_path.iterdir()) == []
