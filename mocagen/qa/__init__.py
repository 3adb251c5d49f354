"""Quality checks of a built dataset and previews of it (never imported by a build):

* ``checks``: ``mocagen validate OUT`` (files, schema, split, then ``gtchecks``).
* ``gtchecks``: ground truth of sampled frames against the template and the pixels.
* ``findings``: ``Finding``, the outcome of one check.
* ``preview``: contact sheets and GIFs (``mocagen preview``).
"""
