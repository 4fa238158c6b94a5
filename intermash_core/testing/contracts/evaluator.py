"""``EvaluatorContract``: the contract of :mod:`intermash_core.interfaces.evaluator`."""

from __future__ import annotations

__all__ = ["EvaluatorContract"]


class EvaluatorContract:
    """What every :class:`~intermash_core.interfaces.Evaluator` guarantees.

    Provide :meth:`make_evaluator` and :meth:`make_inputs` returning ``(hand, grasps, objects)``: grasps that
    cannot hold their object (e.g. the hand 8-10 cm away from it), which every evaluator must evaluate without
    error and report as failures; and :meth:`make_holding_inputs`, grasps known to hold their object (e.g.
    accepted grasps of a shipped dataset, checked with the same protocol), which it must report as successes, so
    an evaluator that always answers "fail" cannot pass.
    """

    def make_evaluator(self):
        raise NotImplementedError

    def make_inputs(self):
        raise NotImplementedError

    def make_holding_inputs(self):
        raise NotImplementedError(
            "EvaluatorContract needs make_holding_inputs() -> (hand, grasps, objects): grasps known to hold"
        )

    def test_grasps_known_to_hold_pass(self, tmp_path):
        import json

        ev = self.make_evaluator()
        hand, grasps, objects = self.make_holding_inputs()
        assert len(grasps) > 0
        rep = ev.evaluate(hand, grasps, objects, out_dir=str(tmp_path))
        got = [(r.index, r.success, r.error) for r in rep.results]
        assert got == [(i, True, None) for i in range(len(grasps))], f"grasps known to hold: {got}"
        assert rep.summary.n == len(grasps) and rep.summary.success_rate == 1 and rep.summary.errors == 0
        rows = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines() if line]
        assert sorted((r["index"], r["success"]) for r in rows) == [(i, True) for i in range(len(grasps))]

    def test_results_per_grasp_and_summary(self, tmp_path):
        ev = self.make_evaluator()
        hand, grasps, objects = self.make_inputs()
        rep = ev.evaluate(hand, grasps, objects, out_dir=str(tmp_path))
        assert len(rep.results) == len(grasps)
        assert [r.index for r in rep.results] == list(range(len(grasps)))
        s = rep.summary
        assert s.n == len(grasps) and s.spec_hash
        # the hands do not touch their objects: each grasp is evaluated (no error) and fails
        assert [(r.success, r.error) for r in rep.results] == [(False, None)] * len(grasps), [
            (r.index, r.success, r.error) for r in rep.results
        ]
        assert s.success_rate == 0 and s.errors == 0, s
        assert (tmp_path / "results.jsonl").is_file() and (tmp_path / "summary.json").is_file()
        import json

        rows = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines() if line]
        assert sorted((r["index"], r["success"]) for r in rows) == [(i, False) for i in range(len(grasps))]

    def test_same_inputs_same_summary(self, tmp_path):
        ev = self.make_evaluator()
        hand, grasps, objects = self.make_inputs()
        a = ev.evaluate(hand, grasps, objects, out_dir=str(tmp_path / "a")).summary
        b = ev.evaluate(hand, grasps, objects, out_dir=str(tmp_path / "b")).summary
        import json

        assert json.dumps(a.results_json(), sort_keys=True) == json.dumps(b.results_json(), sort_keys=True)
