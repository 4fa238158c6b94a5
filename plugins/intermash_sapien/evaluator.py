"""The ``sapien`` evaluator: resumable, parallel (worker subprocesses), one result line per grasp."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import multiprocessing as mp
from collections.abc import Callable, Mapping
from multiprocessing import resource_tracker
from multiprocessing.connection import wait

import numpy as np

from intermash_core.errors import ConfigError, EvaluationError
from intermash_core.files import append_jsonl
from intermash_core.interfaces import EvalReport, Evaluator, require
from intermash_core.types import GraspBatch, GraspResult, ObjectMesh

from .run_folder import evaluate_run, finish_run, grasps_hash, run_identity
from .spec import load_spec, spec_hash

__all__ = ["SapienConfig", "SapienEvaluator", "inputs_hash"]


@dataclasses.dataclass
class SapienConfig:
    """Options of the ``sapien`` evaluator."""

    protocol: str = "dro"  # "dro", "dexgraspnet", "dga", or the path of a spec YAML
    workers: int = 1  # worker subprocesses; 0 evaluates in this process (no crash isolation)
    seed: int = 0  # surface sampling seed for penetration / pre-squeeze
    coacd_threshold: float = 0.05  # concavity threshold for decomposing non-convex objects


def inputs_hash(hand_name: str, grasps: GraspBatch) -> str:
    """Hash of the hand name and the grasps (kept for callers; ``run.json`` records the full run identity)."""
    return hashlib.sha256((hand_name + grasps_hash(grasps)).encode()).hexdigest()[:16]


class _Evaluation:
    """State shared by the in-process path and worker processes."""

    def __init__(self, hand, spec, seed):
        from .scene import HandPhysics

        self.hand = hand.to(dtype="float64")
        self.hp = HandPhysics.from_embodiment(self.hand)
        self.spec = spec
        self.seed = seed
        self.objects: dict[str, tuple] = {}
        self._queries: dict = {}

    def add_object(self, oid, parts, vertices, faces):
        self.objects[oid] = (parts, vertices, faces)
        self._queries = {}  # a replaced mesh must not keep the old one's distance queries

    def run(self, index, q, root, oid, scale) -> dict:
        from intermash_core.geometry.mesh_query import MeshQuery

        from .protocols import run_grasp

        try:
            parts, v, f = self.objects[oid]
            key = (oid, float(scale))
            if key not in self._queries:
                self._queries = {key: MeshQuery(v * scale, f)}  # keep one: grasps arrive grouped by object
            res = run_grasp(
                self.hand,
                self.hp,
                index,
                q,
                root,
                [p * scale for p in parts],
                self._queries[key],
                self.spec,
                self.seed,
            )
        except Exception as exc:  # an unexpected failure is this grasp's error, not the run's
            res = GraspResult(index, None, error=f"{type(exc).__name__}: {exc}")
        return res.to_json()


def _worker_main(conn, spec, seed):
    import signal

    import torch

    # Ctrl-C reaches the whole process group: the parent stops the workers, they must not print tracebacks.
    # SIGINT arrives blocked (inherited from the parent, _sigint_blocked); ignoring it discards one pending.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

    torch.set_num_threads(1)  # one core per worker: the workers are the parallelism
    try:
        hand = conn.recv()[1]  # ("hand", hand): sent over the pipe, not as a spawn argument (see _Worker)
        ev = _Evaluation(hand, spec, seed)
        conn.send(("ready",))
        while True:
            msg = conn.recv()
            if msg[0] == "stop":
                return
            if msg[0] == "object":
                ev.add_object(*msg[1:])
            elif msg[0] == "grasp":
                conn.send(("started", msg[1]))  # the parent now knows a crash from here on is this grasp's
                conn.send(("result", ev.run(*msg[1:])))
    except (EOFError, BrokenPipeError, ConnectionResetError):
        return  # the parent is gone (killed, SIGTERM): nothing to report to, and no traceback to print


@contextlib.contextmanager
def _sigint_blocked():
    """Block SIGINT in this thread while a worker starts; a Ctrl-C in that window is delivered afterwards.

    The spawned interpreter inherits the blocked mask, so a Ctrl-C sent to the process group while it starts
    stays pending in the worker until :func:`_worker_main` ignores SIGINT (which discards it): the worker never
    prints a traceback. The parent keeps its own pending Ctrl-C (ignoring SIGINT here instead would drop it, and
    an interrupted run would silently go on to the end). A no-op off the main thread.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)  # a pending Ctrl-C arrives now: KeyboardInterrupt


def start_with_sigint_blocked(proc) -> None:
    """Start the spawned process ``proc`` with SIGINT blocked in it (it inherits the mask; see _sigint_blocked).

    multiprocessing starts its resource tracker on the first spawn of a process and then *unblocks* SIGINT (it
    does not restore the previous mask): the tracker is started first, so the block holds while ``proc`` starts.
    """
    resource_tracker.ensure_running()
    with _sigint_blocked():
        proc.start()


class _Worker:
    """One spawned evaluation process and the parent's end of its pipe.

    The hand (large: its meshes) goes over the pipe after the start, not as an argument of the spawn: multiprocessing
    writes a spawn's arguments to the child while it still holds the pipe's read end itself, so a child that dies
    before reading them left the parent blocked in that write for good. Over the pipe, whose child end only the
    worker holds, a dead worker is a ``BrokenPipeError`` or an end of file, seen within :data:`START_POLL_S`.
    """

    def __init__(self, ctx, hand, spec, seed, wait: bool = True):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, spec, seed), daemon=True)
        start_with_sigint_blocked(self.proc)
        child.close()
        self.objects: set[str] = set()
        self.inflight: int | None = None  # the grasp sent to it and not yet answered
        self.started = False  # whether it said it started running ``inflight``
        self._hand = hand
        if wait:
            self.wait_ready()

    def wait_ready(self) -> None:
        """Send the hand and wait until the worker is ready (a pool starts all its workers first, then waits:
        they import and load the hand side by side)."""
        hand, self._hand = self._hand, None
        try:
            self.conn.send(("hand", hand))
            while not self.conn.poll(START_POLL_S):  # a worker that dies while it starts is noticed here
                if not self.proc.is_alive():
                    raise EOFError
            msg = self.conn.recv()
        except (EOFError, BrokenPipeError, ConnectionResetError):
            self.proc.join(5)
            raise EvaluationError(
                f"an evaluation worker process died while it started (exit code {self.proc.exitcode}); scripts "
                "that evaluate with workers > 0 must guard their entry point with `if __name__ == '__main__':` "
                "(worker processes are spawned); rerun with workers=0 to see the error in this process"
            ) from None
        if msg[0] != "ready":  # pragma: no cover
            raise EvaluationError(f"evaluation worker failed to start: {msg}")

    def kill(self):
        """Stop at once (an interrupted run: the grasp in flight is not needed)."""
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=5)

    def stop(self):
        try:
            self.conn.send(("stop",))
        except (BrokenPipeError, OSError):
            pass
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()


#: seconds between the parent's checks that a starting worker is still alive
START_POLL_S = 0.5


class _Pool:
    """Worker processes for one hand, kept across ``evaluate`` calls (started once per job)."""

    def __init__(self, hand, spec, seed, n: int):
        self.ctx = mp.get_context("spawn")
        self.hand, self.spec, self.seed = hand, spec, seed
        self.workers = [_Worker(self.ctx, hand, spec, seed, wait=False) for _ in range(n)]
        try:
            for w in self.workers:  # all started before the first is waited for: they start in parallel
                w.wait_ready()
        except BaseException:
            self.kill()
            raise

    def replace(self, w: _Worker) -> _Worker:
        k = self.workers.index(w)
        self.workers[k] = _Worker(self.ctx, self.hand, self.spec, self.seed)
        return self.workers[k]

    def close(self) -> None:
        for w in self.workers:
            w.stop()
        self.workers = []

    def kill(self) -> None:
        for w in self.workers:
            w.kill()
        self.workers = []


class SapienEvaluator(Evaluator):
    """SAPIEN (CPU PhysX) evaluation under the ``dro`` or ``dexgraspnet`` protocol.

    Worker processes start on the first ``evaluate`` that needs them and are kept for later calls with the
    same hand (a synthesis job evaluates chunk after chunk with one pool); :meth:`close` (or leaving a
    ``with`` block) stops them.
    """

    name = "sapien"

    def __init__(self, cfg: SapienConfig | None = None):
        self.cfg = cfg or SapienConfig()
        self.spec = load_spec(self.cfg.protocol)
        self.spec_hash = spec_hash(self.spec)
        if self.cfg.workers < 0:
            raise ConfigError(f"workers must be >= 0, got {self.cfg.workers}")
        self._pool: _Pool | None = None
        self._pool_key = None

    def close(self) -> None:
        """Stop the worker processes (a later ``evaluate`` starts new ones)."""
        if self._pool is not None:
            self._pool.close()
        self._pool, self._pool_key = None, None

    def __del__(self):  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass

    def evaluate(
        self,
        hand,
        grasps: GraspBatch,
        objects: Mapping[str, ObjectMesh],
        out_dir=None,
        progress: Callable[[int, int], None] | None = None,
        indices=None,
    ) -> EvalReport:
        require(hand, "kinematic_tree", "the SAPIEN evaluator")  # here, not first in a worker process
        return evaluate_run(self, hand, grasps, objects, out_dir, progress, indices)

    def run_identity(self, hand, grasps: GraspBatch, objects) -> dict:
        """What ``run.json`` records: everything that changes a result of this evaluator (see run_folder)."""
        return run_identity(
            self.name,
            self.spec["protocol"],
            self.spec_hash,
            {"coacd_threshold": self.cfg.coacd_threshold},
            hand,
            grasps,
            objects,
            self.cfg.seed,
        )

    def _evaluate(self, hand, grasps, objects, out, progress, indices, wanted, done) -> EvalReport:
        from intermash_core.geometry.convex import convex_parts

        results_path = None if out is None else out / "results.jsonl"
        pending = [i for i in wanted if i not in done]
        # group by object (and scale) so worker caches stay warm
        pending.sort(key=lambda i: (grasps.object_ids[i], grasps.object_scales[i], i))
        parts, decompose_s = {}, {}
        for oid in sorted({grasps.object_ids[i] for i in pending}):
            o = objects[oid]
            parts[oid], info = convex_parts(
                o.vertices, o.faces, threshold=self.cfg.coacd_threshold, seed=self.cfg.seed
            )
            decompose_s[oid] = info["seconds"]
        first_of_object = {}
        for i in pending:
            first_of_object.setdefault(grasps.object_ids[i], i)
        total = len(wanted)

        def record(row):
            r = GraspResult.from_json(row)
            oid = grasps.object_ids[r.index]
            r.timing_s["decompose"] = (
                decompose_s.get(oid, 0.0) if first_of_object.get(oid) == r.index else 0.0
            )
            done[r.index] = r
            if results_path is not None:
                append_jsonl(results_path, [r.to_json()])
            if progress is not None:
                progress(sum(1 for i in wanted if i in done), total)

        if progress is not None:
            progress(total - len(pending), total)
        if pending and self.cfg.workers == 0:
            import torch

            threads = torch.get_num_threads()
            torch.set_num_threads(1)  # as in the workers: results do not depend on how grasps are distributed
            try:
                ev = _Evaluation(hand, self.spec, self.cfg.seed)
                for oid, p in parts.items():
                    ev.add_object(oid, p, objects[oid].vertices, objects[oid].faces)
                for i in pending:
                    record(
                        ev.run(
                            i,
                            grasps.joints[i],
                            grasps.root_pose[i],
                            grasps.object_ids[i],
                            float(grasps.object_scales[i]),
                        )
                    )
            finally:
                torch.set_num_threads(threads)
        elif pending:
            self._run_workers(hand, grasps, objects, parts, pending, record)
        return finish_run(done, wanted, grasps, indices, self.spec["protocol"], self.spec_hash, out)

    def _pool_for(self, hand, n_workers: int) -> _Pool:
        key = (hand.name, id(hand), hand.source_files())
        if self._pool is None or self._pool_key != key:
            self.close()
            self._pool, self._pool_key = _Pool(hand, self.spec, self.cfg.seed, n_workers), key
        return self._pool

    def _run_workers(self, hand, grasps, objects, parts, pending, record):
        pool = self._pool_for(hand, max(1, self.cfg.workers))
        try:
            _Dispatch(pool, grasps, objects, parts, list(pending), record).run()
        except BaseException:
            # workers may hold unanswered requests: never reuse them (an interrupt stops them at once)
            if self._pool is not None:
                self._pool.kill()
            self.close()
            raise


class _Dispatch:
    """Hands a pool's workers one grasp at a time and records their results.

    A worker says ``started`` before it runs a grasp, so a dead worker (seen as a broken pipe or an end of
    file, at once) is told apart: one that died before it started the grasp (between grasps, or while it took
    in the grasp's object) is replaced and the grasp goes to the fresh worker, once per grasp; one that died
    while running it costs that grasp, which is recorded with the error (the crash was the grasp's own).
    """

    def __init__(self, pool: _Pool, grasps, objects, parts, queue: list[int], record):
        self.pool, self.grasps, self.objects, self.parts = pool, grasps, objects, parts
        self.queue, self.record = queue, record
        self.workers = pool.workers[: max(1, min(len(pool.workers), len(queue)))]
        self.retried: set[int] = set()

    def run(self) -> None:
        for w in self.workers:
            self._send(w)
        while any(w.inflight is not None for w in self.workers):
            for conn in wait([w.conn for w in self.workers if w.inflight is not None]):
                w = next(x for x in self.workers if x.conn is conn)
                try:
                    msg = conn.recv()
                except (EOFError, ConnectionResetError, OSError):
                    self._died(w)
                    continue
                if msg[0] == "started":
                    w.started = True
                    continue
                w.inflight = None
                self.record(msg[1])
                self._send(w)

    def _send(self, w: _Worker) -> None:
        """Give ``w`` the next grasp of the queue (and its object, the first time it needs it)."""
        if not self.queue:
            return
        i = self.queue.pop(0)
        g, oid = self.grasps, self.grasps.object_ids[i]
        key = (oid, _mesh_key(self.objects[oid]))
        try:
            if key not in w.objects:
                o = self.objects[oid]
                w.conn.send(("object", oid, self.parts[oid], o.vertices, o.faces))
                w.objects.add(key)
            w.conn.send(("grasp", i, g.joints[i], g.root_pose[i], oid, float(g.object_scales[i])))
        except (BrokenPipeError, ConnectionResetError, OSError):
            self._retry(w, i)  # the worker died between grasps: nothing of this grasp ran
            return
        w.inflight, w.started = i, False

    def _retry(self, w: _Worker, i: int) -> None:
        """Grasp ``i`` was not started by the dead worker ``w``: a fresh worker takes it (once per grasp)."""
        w.proc.join(timeout=5)
        if i in self.retried:
            raise EvaluationError(
                f"evaluation workers die before they take a grasp (exit code {w.proc.exitcode}); "
                "rerun with workers=0 to see the error in this process"
            )
        self.retried.add(i)
        self.queue.insert(0, i)
        self._send(self._replace(w))

    def _died(self, w: _Worker) -> None:
        i, started = w.inflight, w.started
        w.inflight = None
        if not started:
            self._retry(w, i)
            return
        w.proc.join(timeout=5)
        err = f"worker process died (exit code {w.proc.exitcode}) while evaluating this grasp"
        self.record(GraspResult(i, None, error=err).to_json())
        self._send(self._replace(w))

    def _replace(self, w: _Worker) -> _Worker:
        k = self.workers.index(w)
        self.workers[k] = self.pool.replace(w)
        return self.workers[k]


def _mesh_key(obj) -> str:
    """A cheap identity of an object's mesh (workers cache meshes by id and this key)."""
    import hashlib

    v = np.ascontiguousarray(obj.vertices[:64], dtype=np.float64)
    return hashlib.sha1(
        v.tobytes() + str(len(obj.vertices)).encode() + str(len(obj.faces)).encode()
    ).hexdigest()[:12]
