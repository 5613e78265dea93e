"""A real second process for the sweep store's tests: ``python blocking_sweep.py K READY
hydroflex-arguments...`` runs ``hydroflex.cli.main(arguments)`` with the sweep's chunk runner
wrapped so that chunk K (0-based) blocks before it runs: it writes READY (its pid) and waits
for SIGUSR1 (then goes on) or a kill. So a test knows exactly how many chunks are on disk
while the sweep holds its store, whatever the machine's speed."""
import os
import signal
import sys

import hydroflex.sweep.executors as executors
from hydroflex.cli import main

block_at, ready = int(sys.argv[1]), sys.argv[2]
real = executors.run_chunk
started = [0]


def run_chunk(model, s, rows, threads=1):
    if started[0] == block_at:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGUSR1})
        tmp = ready + ".tmp"
        with open(tmp, "w") as f:
            f.write(str(os.getpid()))
        os.replace(tmp, ready)
        signal.sigwait({signal.SIGUSR1})
    started[0] += 1
    return real(model, s, rows, threads)


executors.run_chunk = run_chunk
sys.exit(main(sys.argv[3:]))
