"""Imported first by the campaign's forkserver (campaign.WORKER_PRELOAD): its local
workers fly one run at a time, so one numba thread and one OpenMP thread each, set
before numba is imported in the server the workers are forked from (and by a spawned
worker's initializer, campaign._init_worker)."""

import os


def one_thread_each():
    os.environ["NUMBA_NUM_THREADS"] = "1"
    os.environ["OMP_NUM_THREADS"] = "1"


one_thread_each()
