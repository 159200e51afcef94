import os
import subprocess
import sys

import pytest

from sb3_boos.allocator import OPT_OUT_VARIABLE

CYCLES = 10
# A child process: import the algorithm (which tunes the allocator), then count the page faults of allocating,
# touching and freeing a 64 MiB torch block CYCLES times (numpy would ask for huge pages itself, which hides the
# difference). The heap may need to grow once more before a freed block fits the next (alignment padding), so the
# tuned count is not always 0.
FAULTS_OF_REUSED_BLOCKS = f"""
import resource
import torch
import sb3_boos.tdmpc
from sb3_boos.allocator import tune_allocator

def faults_of_blocks(cycles):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(cycles):
        block = torch.ones(64 * 2**20, dtype=torch.uint8)
        del block
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

faults_of_blocks(1)
print(tune_allocator(), faults_of_blocks({CYCLES}))
"""


def faults_of_reused_blocks(tune: str) -> tuple[bool, int]:
    env = {**os.environ, OPT_OUT_VARIABLE: tune}
    out = subprocess.run([sys.executable, "-c", FAULTS_OF_REUSED_BLOCKS], env=env, capture_output=True, text=True, check=True)
    tuned, faults = out.stdout.split()
    return tuned == "True", int(faults)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_the_tuned_allocator_reuses_freed_blocks_and_the_defaults_do_not():
    pages = CYCLES * 64 * 2**20 // os.sysconf("SC_PAGE_SIZE")
    tuned, faults = faults_of_reused_blocks("1")
    assert tuned and faults < pages // 4, f"{faults} faults touching {CYCLES} reused 64 MiB blocks ({pages} pages)"
    tuned, faults = faults_of_reused_blocks("0")  # the opt-out keeps glibc's defaults: each block is mapped afresh
    assert not tuned and faults > 3 * pages // 4
