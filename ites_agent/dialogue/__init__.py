"""The conversation: a dialogue manager with no screen, and the drivers that run it.

`manager.DialogueManager` takes `events` (a reply heard, a key pressed, the hand stopped, a
job done) and answers with `actions` (say this, show that, listen, run a job, emit the task
model). Three drivers share it: the Textual app (`ites_agent.tui`), the hands-free voice loop
(`voice.VoiceDriver`) and the scripted runner for tests (`script.run_script`). What the agent
says is data in `prompts/dialogue.toml` (`prompts.Prompts`); the pipeline is reached through
one adapter (`jobs.run_job`).
"""

from ites_agent.dialogue.manager import KEYMAP, DialogueManager, Question, Turn

__all__ = ["KEYMAP", "DialogueManager", "Question", "Turn"]
