"""What commands report, shared by ``mocagen.cli`` and ``mocagen.bench``.

* ``jsonout``: ``--json`` output, stdout carrying the JSON and nothing else (``JsonOutput``);
* ``summary``: the summary of a built dataset ``mocagen inspect`` prints (``dataset_summary``),
  read through ``mocagen.shards``.
"""
