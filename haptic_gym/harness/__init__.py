"""The run harness every study shares: episodes, worker pool, Ray backend, results file, versions.

* :mod:`.episode`: :class:`~.episode.Episode` (the key of one episode and of its record) and
  :func:`~.episode.run_one` (what one worker runs: an episode function, turned into its record);
* :mod:`.pool`: the local backend, ``spawn`` worker processes that follow their parent;
* :mod:`.ray_backend`: the same episodes as Ray tasks (optional ``ray`` extra);
* :mod:`.store`: the results file (JSON lines, each sealed by a SHA-256, repaired on load into a
  side file, locked per run);
* :mod:`.versions`: what a record was made with (package versions, the source digest, the
  episode function, a plug-in PC's source digest), which decides whether a stored record is reused;
* :mod:`.run`: reuse the stored records, run the rest on a backend with a progress bar, store.

The leaderboard (:mod:`haptic_gym.leaderboard`), the Z-width sweep
(:mod:`haptic_gym.studies.zwidth`) and the convergence study
(:mod:`haptic_gym.studies.convergence`) run on it. Nothing here knows a suite or a score.
"""
