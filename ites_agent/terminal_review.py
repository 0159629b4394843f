"""Plain terminal prompts for `ites encode` without `--yes`: one question per proposal.

Why separate from the Textual app: batch encoding over a pipe or a plain SSH shell needs
nothing but stdin/stderr. Each answer goes through `editing`, so it is saved and undoable like
any other decision.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from ites_agent import editing
from ites_agent.session import Session

Ask = Callable[[str], bool]


def ask_on_terminal(question: str) -> bool:
    """Ask a yes/no question on stderr; Enter means yes. End of input means no."""
    sys.stderr.write(f"{question} [Y/n] ")
    sys.stderr.flush()
    answer = sys.stdin.readline()
    if not answer:
        sys.stderr.write("\n")
        return False
    return answer.strip().lower() in ("", "y", "yes")


def review_proposals(session: Session, ask: Ask = ask_on_terminal) -> list[str]:
    """Ask about each open proposal, apply the accepted ones; returns what was done."""
    done: list[str] = []
    for seg in list(session.state.segments):
        if seg.state != "kept" or not seg.proposal:
            continue
        said = f'"{seg.transcript}"' if seg.transcript else "no speech"
        where = f"Segment {seg.index} ({seg.start_s:.1f}-{seg.end_s:.1f} s, {said})"
        if seg.proposal == "ignore":
            if ask(f"{where}: {seg.proposal_reason}. Ignore it?"):
                editing.ignore(session, seg.index)
                done.append(f"ignored segment {seg.index}")
        elif seg.proposal == "merge_next":
            try:
                other = editing.neighbour(session, seg.index, "next")
            except Exception:  # noqa: BLE001 - the neighbour may have been ignored meanwhile
                continue
            if ask(f"{where}: {seg.proposal_reason}. Merge it with segment {other}?"):
                editing.merge(session, seg.index, other)
                done.append(f"merged segments {seg.index} and {other}")
        elif seg.proposal == "split" and seg.split is not None:
            at = seg.split.frame / float(session.state.fps or 30.0)
            if ask(f'{where}: two instructions. Split it at {at:.1f} s into "{seg.split.first}"'
                   f' and "{seg.split.second}"?'):
                new = editing.split(session, seg.index)
                done.append(f"split segment {seg.index}; its second part is segment {new}")
        elif seg.proposal == "split":
            sys.stderr.write(f"{where}: {seg.proposal_reason}; kept as one step.\n")
    return done
