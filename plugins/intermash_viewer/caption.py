"""The caption of a grasp scene: where the grasp is, its object and hand and, in an evaluation folder, its
result (success, per-push verdicts and displacements, penetration)."""

from __future__ import annotations

__all__ = ["grasp_caption"]


def grasp_caption(source, rec) -> str:
    """Markdown: the grasp's position, object, hand and (evaluation folders) its result."""
    lines = [
        f"**grasp {rec.position + 1} / {len(source)}** (index {rec.index} in its grasp file)",
        f"object `{rec.object_id}` x {rec.object_scale:.3g}, hand `{rec.hand}`",
    ]
    if getattr(source, "kind", "") == "eval":
        r = rec.result
        if r is None:
            lines.append("**not evaluated**")
        elif r.get("error"):
            lines.append(f"**error**: {r['error']}")
        else:
            lines.append("**success**" if r.get("success") else "**failure**")
            ok = [bool(o) for o in (r.get("per_direction_ok") or [])]
            disp = [None if d is None else float(d) for d in (r.get("displacement_m") or [])]
            if ok:
                labels = _push_labels(getattr(source, "protocol", None), len(ok))
                cells = []
                for k, lab in enumerate(labels):
                    mm = f" {1000 * disp[k]:.1f} mm" if k < len(disp) and disp[k] is not None else ""
                    cells.append(f"{lab} {'ok' if ok[k] else 'FAIL'}{mm}")
                held = sum(ok)
                lines.append(
                    f"Suc.6 {'yes' if held == len(ok) else 'no'} ({held}/{len(ok)} pushes held): "
                    + ", ".join(cells)
                )
                if len(disp) == len(ok) + 1 and disp[-1] is not None:  # dro appends the total displacement
                    lines.append(f"total displacement {1000 * disp[-1]:.1f} mm")
            pen = r.get("penetration_mm")
            if pen is not None:
                lines.append(f"penetration {float(pen):.2f} mm, contacts {r.get('contacts', '?')}")
    return "  \n".join(lines)


def _push_labels(protocol: str | None, n: int) -> list[str]:
    from .sources import PUSH_LABELS

    labels = list(PUSH_LABELS.get(protocol or "", ()))
    return labels[:n] if len(labels) >= n else [str(k + 1) for k in range(n)]
