"""``ObjectSetContract``: the contract of :mod:`intermash_core.interfaces.objects`."""

from __future__ import annotations

import pytest

__all__ = ["ObjectSetContract"]


class ObjectSetContract:
    """What every :class:`~intermash_core.interfaces.ObjectSet` guarantees. Provide :meth:`make_object_set`."""

    def make_object_set(self):
        raise NotImplementedError

    def test_ids_split_and_meshes(self):
        import numpy as np

        s = self.make_object_set()
        ids = s.ids()
        assert ids and len(set(ids)) == len(ids) and ids == s.ids()
        assert set(s.ids("train")) | set(s.ids("test")) == set(ids)
        assert not set(s.ids("train")) & set(s.ids("test"))
        for oid in ids[:5]:
            o = s.get_object(oid)
            assert o.id == oid and o.vertices.ndim == 2 and o.faces.shape[1] == 3
            assert np.isfinite(o.vertices).all()
            m = o.to_trimesh()
            assert m.is_watertight, f"object {oid!r} is not watertight"

    def test_unknown_id_lists_known(self):
        from intermash_core.errors import UnknownComponentError

        s = self.make_object_set()
        with pytest.raises(UnknownComponentError) as e:
            s.get_object("no-such-object-id")
        msg = str(e.value)
        assert "'no-such-object-id'" in msg, msg
        # UnknownComponentError lists the known names, sorted and comma-separated (the first LISTED of them, then
        # "and N more"), then maybe a hint: "object 'x' is not registered; known objects: a, b. Did you mean 'y'?"
        from intermash_core.errors import LISTED

        head = f"; known {e.value.kind}s: "
        assert head in msg, msg
        listed = msg.split(head, 1)[1].split(". Did you mean", 1)[0].removesuffix(".")
        ids = sorted(s.ids())
        more = len(ids) - LISTED
        if more > 0:
            assert listed.endswith(f" and {more} more"), f"{len(ids)} ids, no 'and {more} more': {msg[:300]}"
            listed = listed.removesuffix(f" and {more} more")
        listed = listed.split(", ")
        # exactly the first known ids, each once, sorted: none missing, none invented, none repeated
        shown = ids[:LISTED]
        missing, extra = sorted(set(shown) - set(listed)), sorted(set(listed) - set(ids))
        assert not missing, f"known ids missing from the message: {missing[:10]} (message: {msg[:300]})"
        assert not extra, f"the message lists ids the set does not have: {extra[:10]} (message: {msg[:300]})"
        assert listed == shown, f"listed {len(listed)} ids, expected the first {len(shown)} of {len(ids)}"
        assert e.value.known == ids  # the exception keeps every name
