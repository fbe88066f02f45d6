"""`python crash_launcher.py FD train ARGS...`: the real `cac-explain train ARGS`, with the loop's
phases announced on file descriptor FD (the write end of a pipe), so a crash test can kill -9 the
trainer inside the phase it picked rather than wherever a timer happens to land.

Nothing in the trainer changes: four of its callables are wrapped in this process only, and each
writes ``begin NAME`` when entered and ``end NAME`` when it returns, one line per write:
``update`` (a gradient update), ``causal`` (a causal step: discovery and its timeline record),
``evaluation`` (the deterministic episodes, before their record is appended) and ``checkpoint``
(the policy file, then the resume state and its marker).
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from typing import Any

from cac_explain.agents import CausalSAC
from cac_explain.cli import main
from cac_explain.training import trainer


def announced(name: str, fd: int, function: Callable[..., Any]) -> Callable[..., Any]:
    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        os.write(fd, f"begin {name}\n".encode())
        result = function(*args, **kwargs)
        os.write(fd, f"end {name}\n".encode())
        return result

    return wrapper


if __name__ == "__main__":
    fd = int(sys.argv[1])
    CausalSAC.update = announced("update", fd, CausalSAC.update)
    trainer.Trainer._causal_step = announced("causal", fd, trainer.Trainer._causal_step)
    trainer.evaluate = announced("evaluation", fd, trainer.evaluate)
    trainer.Trainer.checkpoint = announced("checkpoint", fd, trainer.Trainer.checkpoint)
    sys.exit(main(sys.argv[2:]))
