"""The before-and-after robustness report (``focalad-rl report``).

One concept per module, in the order the command uses them:

- :mod:`.cache`        fingerprints (weights, dataset manifest, protocol) and the on-disk evaluation cache
- :mod:`.results`      open- and closed-loop evaluation of every compared policy, through the cache
- :mod:`.findings`     before-vs-after comparisons as plain sentences, a change only when significant (paired
                       exact McNemar for rates, seed spread or a practical threshold open loop)
- :mod:`.curves`       training curves of a fine-tuning run from its logs
- :mod:`.figures`      matplotlib figures (the headline failure rates, the paper's Fig. IncreaseRate, training
                       curves)
- :mod:`.overlay`      drawing the ego plan, predicted agent motions and ELAI's top-k links on an ego view
- :mod:`.qualitative`  episodes where "before" and "after" differ in failure, replayed side by side as an
                       ego-centred animation and a PNG strip
- :mod:`.document`     the report's sections (headline and pictures first), built from ``metrics.json`` alone
- :mod:`.markdown`, :mod:`.html`  the two renderings of that document (``report.md``, ``index.html``)
- :mod:`.build`        the command: evaluate → metrics.json → figures → report.md / index.html
"""
