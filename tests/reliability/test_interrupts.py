"""Ctrl-C lands where it can stop a run: never inside an import, never in a worker that is still starting.

Found by sending SIGINT to the process group of ``intermash eval --workers 2`` at 30 moments of its start-up: a
Ctrl-C inside a third-party import turned into ``ImportError: initialization failed`` (swallowed by optional
imports: the run went on to the end and exited 0), and a worker that was being spawned printed a
``KeyboardInterrupt`` traceback (multiprocessing's resource tracker unblocks SIGINT when it starts).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap


def _python(code: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, capture_output=True, text=True, timeout=120
    )


def test_a_ctrl_c_during_an_import_arrives_after_it(tmp_path):
    (tmp_path / "slow_module.py").write_text(
        "import signal\nsignal.raise_signal(signal.SIGINT)  # Ctrl-C in the middle of the import\n"
        "x = sum(range(100_000))\nDONE = True\n"
    )
    r = _python(
        """
        import sys, time
        from intermash_core.cli import _interrupt_outside_imports
        _interrupt_outside_imports()
        sys.path.insert(0, ".")
        try:
            import slow_module
            print("imported", slow_module.DONE)
            t0 = time.time()
            while time.time() - t0 < 10:
                pass
            print("never interrupted")
        except KeyboardInterrupt:
            m = sys.modules.get("slow_module")
            print("interrupted after the import:", getattr(m, "DONE", False))
        """,
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split("\n")[:2] == ["imported True", "interrupted after the import: True"], r.stdout


def test_workers_start_with_sigint_blocked_even_the_first(tmp_path):
    # The child raises SIGINT on itself at once: blocked (inherited mask) it stays pending and the child exits 0;
    # unblocked it dies of KeyboardInterrupt (exit code 1). A fresh interpreter, so the resource tracker is not
    # running yet when the first child starts.
    r = _python(
        """
        import multiprocessing as mp, signal
        from intermash_sapien.evaluator import start_with_sigint_blocked
        if __name__ == "__main__":
            ctx = mp.get_context("spawn")
            codes = []
            for _ in range(2):
                p = ctx.Process(target=signal.raise_signal, args=(signal.SIGINT,))
                start_with_sigint_blocked(p)
                p.join(60)
                codes.append(p.exitcode)
            print(codes)
            # the parent's own mask is restored: a Ctrl-C reaches it
            print(signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, []))
        """,
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["[0,", "0]", "False"], (r.stdout, r.stderr[-2000:])
