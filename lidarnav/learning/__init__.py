"""Learning stage: imitation-learning demonstrations (paper 000), datasets, augmentation, models, trainers.

Modules (each imports its heavy dependencies itself; importing this package loads nothing heavy, no torch):

- ``expert``   — waypoint tours A → B → … → F → A driven by the classic Navigator, recorded at 10 Hz.
- ``dataset``  — the shard format (``.npz``), ``manifest.json``, ``open_dataset`` and the behaviour quantisation.
- ``collect``  — ``lidarnav dataset collect``: one task per (world kind, world seed), on Ray or in-process, resumable.
- ``augment``  — paper 000 §IV.B: stage 1 affine transforms (``paper`` / ``consistent`` labels), stage 2 merging.
- ``cli_learning`` — the ``dataset`` and ``train`` typer sub-apps.
"""
