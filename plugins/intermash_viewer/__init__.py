"""The grasp viewer: ``intermash view`` for grasp files, token folders, evaluation folders and hands.

Modules: :mod:`.sources` (what a path is and what it holds), :mod:`.scene` (the scene of a grasp, built from
:mod:`.layers`, :mod:`.colours`, :mod:`.hand_view`, :mod:`.contact`, :mod:`.patches` and :mod:`.caption`: plain
arrays, no browser), :mod:`.server` (the live viser viewer), :mod:`.export` (a self-contained HTML page),
:mod:`.snapshot` (headless-Chromium screenshots), :mod:`.cli`. Talks to the rest of intermash only through
``intermash_core``.
"""
