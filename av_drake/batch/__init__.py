"""The generic batch engine: resumable JSONL runs on a process pool or Dask, and summary tables.

It imports no method; a method hands it a top-level run function and a list of job dicts.
"""
