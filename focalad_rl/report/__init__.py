"""The before-and-after robustness report (``focalad-rl report``).

One concept per module, in the order the command uses them:

- :mod:`.cache`        fingerprints (weights, dataset manifest, protocol) and the on-disk evaluation cache
- :mod:`.results`      open- and closed-loop evaluation of every compared policy, through the cache
- :mod:`.findings`     before-vs-after comparisons as plain sentences with deltas and intervals
- :mod:`.curves`       training curves of a fine-tuning run from its logs
- :mod:`.figures`      matplotlib figures (the paper's Fig. IncreaseRate, training curves)
- :mod:`.overlay`      drawing the ego plan, predicted agent motions and ELAI's top-k links on a frame
- :mod:`.qualitative`  episodes where "before" and "after" differ, replayed as GIFs and PNG strips
- :mod:`.document`     the report's sections, built from ``metrics.json`` alone
- :mod:`.markdown`, :mod:`.html`  the two renderings of that document (``report.md``, ``index.html``)
- :mod:`.build`        the command: evaluate → metrics.json → figures → report.md / index.html
"""
