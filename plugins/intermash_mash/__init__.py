"""The InterMASH representation: fixed Fibonacci anchors, per-anchor SH patches of hand and object, SH contact."""

__all__: list[str] = []
