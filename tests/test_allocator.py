import os
import subprocess
import sys

import pytest

from sb3_boos.allocator import OPT_OUT_VARIABLE

# A child process: import the algorithm (which tunes the allocator), then count the page faults of touching a
# freshly allocated 64 MiB torch block twice, the second time after freeing the first (numpy would ask for huge
# pages itself, which hides the difference).
FAULTS_OF_A_REUSED_BLOCK = """
import resource, sys
import torch
import sb3_boos.tdmpc
from sb3_boos.allocator import tune_allocator

def faults_of_a_fresh_block():
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    block = torch.ones(64 * 2**20, dtype=torch.uint8)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    del block
    return faults

faults_of_a_fresh_block()
print(tune_allocator(), faults_of_a_fresh_block())
"""


def faults_of_a_reused_block(tune: str) -> tuple[bool, int]:
    env = {**os.environ, OPT_OUT_VARIABLE: tune}
    out = subprocess.run([sys.executable, "-c", FAULTS_OF_A_REUSED_BLOCK], env=env, capture_output=True, text=True, check=True)
    tuned, faults = out.stdout.split()
    return tuned == "True", int(faults)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_the_tuned_allocator_reuses_freed_blocks_and_the_defaults_do_not():
    pages = 64 * 2**20 // os.sysconf("SC_PAGE_SIZE")
    tuned, faults = faults_of_a_reused_block("1")
    assert tuned and faults < pages // 10, f"{faults} faults touching a reused {pages}-page block"
    tuned, faults = faults_of_a_reused_block("0")  # the opt-out keeps glibc's defaults: the block is mapped afresh
    assert not tuned and faults > pages // 2
