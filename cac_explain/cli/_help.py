"""The help format of every sub-command."""

from __future__ import annotations

import argparse


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default, except None and on-off flags: options without a default say in
    their help what happens without them (a preset's value, "the last step"), and "(default:
    None)" would contradict it; a flag's default is its absence ("--no-warm-cache (default:
    True)" reads as if the flag were on)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        flag = action.nargs == 0 and isinstance(action.const, bool)  # store_true, store_false
        if action.default is None or flag:
            return action.help
        return super()._get_help_string(action)
